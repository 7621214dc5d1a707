"""Tests of the flexible-axis model and its exact simulation."""
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from vibration_shaping_ros.core import flexible_axis
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis, StreamingSimulator
from vibration_shaping_ros.core.limits import Mode


def quintic(times, t0, duration, distance, p0=0.0):
    """Closed-form rest-to-rest quintic: rows p, v, a (independent of the package)."""
    s = np.clip((np.asarray(times, dtype=float) - t0) / duration, 0.0, 1.0)
    p = p0 + distance * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    v = distance / duration * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4)
    a = distance / duration ** 2 * (60 * s - 180 * s ** 2 + 120 * s ** 3)
    return np.vstack([p, v, a])


def one_mode_system(mode, gamma=1.0):
    """State space of e'' + 2 z w e' + w^2 e = -gamma u written from the ODE."""
    w, z = 2 * math.pi * mode.frequency_hz, mode.damping
    return (np.array([[0.0, 1.0], [-w * w, -2 * z * w]]), np.array([[0.0], [-gamma]]),
            np.array([[1.0, 0.0]]), np.array([[0.0]]))


def lsim_deflection(system, t_fine, u_fine):
    """Deflection from scipy's lsim (linear interpolation of u on a very fine grid)."""
    _, y, _ = scipy.signal.lsim(system, u_fine, t_fine)
    return y


FINE_FACTOR = 200


def fine_and_coarse(t_end, coarse_step=1e-3):
    """Fine grid for lsim and the indices of the coarse grid inside it."""
    n_coarse = int(round(t_end / coarse_step))
    t_fine = np.linspace(0.0, t_end, n_coarse * FINE_FACTOR + 1)
    return t_fine, np.arange(0, len(t_fine), FINE_FACTOR)


def test_single_mode_matches_lsim():
    mode = Mode(3.0, 0.05)
    axis = FlexibleAxis.from_modes([mode])
    t_fine, coarse = fine_and_coarse(1.5)
    motion = quintic(t_fine, 0.1, 0.7, 0.2)
    reference = lsim_deflection(one_mode_system(mode), t_fine, motion[2])[coarse]
    t = t_fine[coarse]
    result = axis.simulate(t, *quintic(t, 0.1, 0.7, 0.2))
    peak = np.max(np.abs(reference))
    assert peak > 1e-4
    assert np.max(np.abs(result.deflection - reference)) < 1e-8 * peak
    assert result.state.shape == (2,)
    assert result.deflection[-1] == pytest.approx(axis.deflection(result.state), abs=1e-15)


def test_three_modes_match_sum_of_lsim():
    modes = [Mode(7.0, 0.02), Mode(2.0, 0.1), Mode(15.0, 0.0)]
    gamma = [0.5, 1.0, -0.3]
    axis = FlexibleAxis.from_modes(modes, gamma)
    assert [m.frequency_hz for m in axis.modes] == [2.0, 7.0, 15.0]
    np.testing.assert_allclose(axis.participation, [1.0, 0.5, -0.3])
    t_fine, coarse = fine_and_coarse(1.0)
    u = quintic(t_fine, 0.05, 0.5, -0.3)[2]
    reference = sum(lsim_deflection(one_mode_system(m, g), t_fine, u)
                    for m, g in zip(modes, gamma))[coarse]
    t = t_fine[coarse]
    result = axis.simulate(t, *quintic(t, 0.05, 0.5, -0.3))
    peak = np.max(np.abs(reference))
    assert np.max(np.abs(result.deflection - reference)) < 1e-8 * peak
    # e' agrees with the derivative of the reference on the fine grid
    rate_ref = np.gradient(sum(lsim_deflection(one_mode_system(m, g), t_fine, u)
                               for m, g in zip(modes, gamma)), t_fine)[coarse]
    assert np.max(np.abs(result.deflection_rate - rate_ref)) < 1e-4 * np.max(np.abs(rate_ref))


def absolute_chain_system(m, k, d):
    """Chain of eq. 1 in absolute coordinates: inputs (q0, q0'), output q_n (independent)."""
    n = len(m)
    stiff = np.zeros((n, n))
    damp = np.zeros((n, n))
    bk = np.zeros(n)
    bd = np.zeros(n)
    for i in range(n):
        # force on mass i from spring i (to mass i-1 or the actuator) and spring i+1
        stiff[i, i] += k[i]
        damp[i, i] += d[i]
        if i == 0:
            bk[0] += k[0]
            bd[0] += d[0]
        else:
            stiff[i, i - 1] -= k[i]
            damp[i, i - 1] -= d[i]
        if i + 1 < n:
            stiff[i, i] += k[i + 1]
            damp[i, i] += d[i + 1]
            stiff[i, i + 1] -= k[i + 1]
            damp[i, i + 1] -= d[i + 1]
    minv = np.diag(1.0 / np.asarray(m, dtype=float))
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ stiff, -minv @ damp]])
    b = np.vstack([np.zeros((n, 2)), minv @ np.column_stack([bk, bd])])
    c = np.zeros((1, 2 * n))
    c[0, n - 1] = 1.0
    return a, b, c, np.zeros((1, 2))


CHAIN = ([1.0, 0.5, 0.8], [4000.0, 2500.0, 3000.0], [2.0, 1.0, 3.0])


def test_mass_chain_matches_lsim_of_absolute_model():
    axis = FlexibleAxis.from_mass_chain(*CHAIN)
    t_fine, coarse = fine_and_coarse(0.8)
    motion = quintic(t_fine, 0.05, 0.3, 0.1)
    _, q_tip, _ = scipy.signal.lsim(absolute_chain_system(*CHAIN), motion[:2].T, t_fine)
    reference = (q_tip - motion[0])[coarse]
    t = t_fine[coarse]
    result = axis.simulate(t, *quintic(t, 0.05, 0.3, 0.1))
    peak = np.max(np.abs(reference))
    assert peak > 1e-5
    assert np.max(np.abs(result.deflection - reference)) < 1e-8 * peak


def test_one_mass_chain_is_the_analytic_mode():
    m, k, d = 2.5, 900.0, 3.0
    axis = FlexibleAxis.from_mass_chain([m], [k], [d])
    (mode,) = axis.modes
    assert mode.omega == pytest.approx(math.sqrt(k / m), rel=1e-12)
    assert mode.damping == pytest.approx(d / (2 * math.sqrt(k * m)), rel=1e-10)
    np.testing.assert_allclose(axis.participation, [1.0], rtol=1e-12)


def test_three_mass_chain_modes_match_quadratic_eigenproblem():
    m, k, d = CHAIN
    n = len(m)
    stiff = np.zeros((n, n))
    damp = np.zeros((n, n))
    for i in range(n):
        for mat, val in ((stiff, k), (damp, d)):
            mat[i, i] += val[i]
            if i > 0:
                mat[i - 1, i - 1] += val[i]
                mat[i, i - 1] -= val[i]
                mat[i - 1, i] -= val[i]
    # (lambda^2 M + lambda D + K) phi = 0 as a generalised eigenproblem of size 2n
    left = np.block([[np.zeros((n, n)), np.eye(n)], [-stiff, -damp]])
    right = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), np.diag(m)]])
    lam = scipy.linalg.eig(left, right, right=False)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    axis = FlexibleAxis.from_mass_chain(m, k, d)
    freqs = [mode.frequency_hz for mode in axis.modes]
    np.testing.assert_allclose(freqs, np.abs(lam) / (2 * math.pi), rtol=1e-10)
    np.testing.assert_allclose([mode.damping for mode in axis.modes],
                               -lam.real / np.abs(lam), rtol=1e-8)
    assert freqs == sorted(freqs)
    # undamped: the natural frequencies are the generalised eigenvalues of (K, M)
    undamped = FlexibleAxis.from_mass_chain(m, k, [0.0] * n)
    w2 = scipy.linalg.eigh(stiff, np.diag(m), eigvals_only=True)
    np.testing.assert_allclose([mode.omega for mode in undamped.modes], np.sqrt(w2),
                               rtol=1e-10)
    assert all(mode.damping == 0.0 for mode in undamped.modes)


@pytest.mark.parametrize('dampings', [[0.0, 0.0, 0.0], 'proportional'])
def test_chain_modes_and_participation_reproduce_the_chain(dampings):
    m, k, _ = CHAIN
    if dampings == 'proportional':
        dampings = [2e-4 * kk for kk in k]          # D = 2e-4 K: classical damping
    chain = FlexibleAxis.from_mass_chain(m, k, dampings)
    modal = FlexibleAxis.from_modes(chain.modes, chain.participation)
    t = np.arange(0.0, 0.6, 5e-4)
    samples = quintic(t, 0.02, 0.25, 0.05)
    e_chain = chain.simulate(t, *samples)
    e_modal = modal.simulate(t, *samples)
    peak = np.max(np.abs(e_chain.deflection))
    assert np.max(np.abs(e_chain.deflection - e_modal.deflection)) < 1e-9 * peak
    np.testing.assert_allclose(chain.residual_envelope(e_chain.state),
                               modal.residual_envelope(e_modal.state),
                               rtol=1e-7, atol=1e-12 * peak)
    assert np.sum(chain.participation) == pytest.approx(1.0, rel=1e-9)  # static: sum = 1


def test_coarse_and_fine_sampling_agree_for_a_quintic_input():
    axis = FlexibleAxis.from_modes([Mode(4.0, 0.03), Mode(11.0, 0.0)], [1.0, 0.4])
    poly = np.polynomial.Polynomial([0.1, -0.2, 0.3, 0.5, -0.4, 0.2])

    def samples(t):
        return poly(t), poly.deriv(1)(t), poly.deriv(2)(t)

    coarse = np.array([0.0, 0.13, 0.5, 0.51, 0.9, 1.3])      # non-uniform, long steps
    fine = np.union1d(np.linspace(0.0, 1.3, 1301), coarse)
    res_coarse = axis.simulate(coarse, *samples(coarse))
    res_fine = axis.simulate(fine, *samples(fine))
    at = np.searchsorted(fine, coarse)
    peak = np.max(np.abs(res_fine.deflection))
    # the only difference left is round-off of the 1300 fine steps
    np.testing.assert_allclose(res_coarse.deflection, res_fine.deflection[at],
                               atol=5e-12 * peak, rtol=0)
    np.testing.assert_allclose(res_coarse.state, res_fine.state, atol=5e-11 * peak, rtol=0)


def test_state_within_matches_a_split_step():
    axis = FlexibleAxis.from_modes([Mode(4.0, 0.03)])
    poly = np.polynomial.Polynomial([0.0, 0.1, 0.3, -0.5, 0.2, 0.1])

    def sample(t):
        return (poly(t), poly.deriv(1)(t), poly.deriv(2)(t))

    x0 = np.array([1e-3, -2e-2])
    mid = axis.state_within(x0, 0.4, sample(0.0), sample(0.4), 0.15)
    split = axis.step(x0, 0.15, sample(0.0), sample(0.15))
    np.testing.assert_allclose(mid, split, rtol=1e-12, atol=1e-15)
    end = axis.state_within(x0, 0.4, sample(0.0), sample(0.4), 0.4)
    np.testing.assert_allclose(end, axis.step(x0, 0.4, sample(0.0), sample(0.4)),
                               rtol=1e-12, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.01, 0.3), min_size=1, max_size=6),
       st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))
def test_exact_for_any_quintic_and_any_sample_times(steps, coefficients):
    axis = FlexibleAxis.from_modes([Mode(3.0, 0.05)])
    poly = np.polynomial.Polynomial(coefficients)
    times = np.concatenate([[0.0], np.cumsum(steps)])
    fine = np.concatenate([np.linspace(a, b, 41)[:-1] for a, b in zip(times, times[1:])]
                          + [times[-1:]])

    def run(t):
        return axis.simulate(t, poly(t), poly.deriv(1)(t), poly.deriv(2)(t)).state

    x_coarse, x_fine = run(times), run(fine)
    # round-off eps |p| of the fine positions becomes an acceleration error ~ 60 eps |p| / h^2
    # in the Hermite rebuild, so e' may be off by ~ 1e-13 |p| / h: allow for it
    tol = 1e-9 * np.max(np.abs(x_fine)) \
        + 1e-12 * np.max(np.abs(poly(fine))) / np.min(np.diff(fine))
    assert np.max(np.abs(x_coarse - x_fine)) <= tol


def test_streaming_equals_batch():
    axis = FlexibleAxis.from_mass_chain(*CHAIN)
    rng = np.random.default_rng(3)
    t = np.cumsum(np.concatenate([[0.0], rng.uniform(5e-4, 2e-3, 400)]))
    samples = quintic(t, 0.01, 0.3, 0.1)
    batch = axis.simulate(t, *samples, keep_states=True)
    sim = StreamingSimulator(axis)
    streamed = [sim.push(t[0], *samples[:, 0])]
    for i in range(1, len(t)):
        streamed.append(sim.push(t[i], *samples[:, i]))
    np.testing.assert_allclose(streamed, batch.deflection, rtol=0,
                               atol=1e-13 * np.max(np.abs(batch.deflection)))
    np.testing.assert_allclose(sim.state, batch.state, rtol=1e-12, atol=1e-15)
    other = axis.streaming()
    for i in range(len(t) - 1):
        other.advance(t[i], tuple(samples[:, i]), t[i + 1], tuple(samples[:, i + 1]))
    np.testing.assert_allclose(other.state, batch.state, rtol=1e-12, atol=1e-15)
    assert other.time == t[-1]
    assert other.deflection == pytest.approx(batch.deflection[-1], abs=1e-15)


def test_uniform_grid_needs_one_matrix_exponential(monkeypatch):
    calls = []

    def counting_expm(matrix):
        calls.append(matrix.shape)
        return scipy.linalg.expm(matrix)

    monkeypatch.setattr(flexible_axis, 'expm', counting_expm)
    axis = FlexibleAxis.from_modes([Mode(5.0, 0.02), Mode(9.0, 0.01), Mode(20.0, 0.0)])
    t = 0.3 + np.arange(2000) * 1e-3                   # float noise in the steps
    axis.simulate(t, *quintic(t, 0.3, 1.5, 0.4))
    assert len(calls) == 1
    sim = axis.streaming()
    for i in range(50):
        sim.advance(t[i], (0.0, 0.0, 0.0), t[i + 1], (0.0, 0.0, 0.0))
    assert len(calls) == 1


def test_free_response_matches_matrix_exponential_and_envelope():
    for axis in (FlexibleAxis.from_modes([Mode(2.0, 0.05), Mode(6.0, 0.01)], [1.0, 0.3]),
                 FlexibleAxis.from_mass_chain(*CHAIN)):
        rng = np.random.default_rng(1)
        x = rng.normal(size=axis.order) * 1e-3
        tau = np.linspace(0.0, 2.0, 301)
        e, rate = axis.free_response(x, tau)
        expected = np.array([scipy.linalg.expm(axis.a * s) @ x for s in tau])
        scale = np.max(np.abs(expected @ axis.c))
        np.testing.assert_allclose(e, expected @ axis.c, atol=1e-10 * scale, rtol=0)
        np.testing.assert_allclose(rate, expected @ axis.c_rate,
                                   atol=1e-10 * np.max(np.abs(expected @ axis.c_rate)),
                                   rtol=0)
        assert np.all(np.abs(e) <= axis.free_decay_bound(x, tau) * (1 + 1e-9))
        np.testing.assert_allclose(axis.mode_states(x)[:, 0].sum(), axis.deflection(x),
                                   rtol=1e-9)


def test_free_decay_peaks_lie_on_the_envelope():
    mode = Mode(2.0, 0.08)
    s, wd = mode.decay_rate, mode.damped_omega
    axis = FlexibleAxis.from_modes([mode])
    t = np.arange(0.0, 0.6 + 1e-12, 1e-3)
    end = axis.simulate(t, *quintic(t, 0.0, 0.6, 0.3)).state
    (r_end,) = axis.residual_envelope(end)
    # an independent free decay: lsim from the end state with zero input
    tau = np.linspace(0.0, 3.0, 300001)
    _, e, _ = scipy.signal.lsim(one_mode_system(mode), np.zeros_like(tau), tau, X0=end)
    inner = np.flatnonzero((np.abs(e[1:-1]) >= np.abs(e[:-2]))
                           & (np.abs(e[1:-1]) >= np.abs(e[2:]))) + 1
    assert len(inner) >= 10
    # refine each sampled peak of |e| by the parabola through its three samples
    left, mid, right = np.abs(e[inner - 1]), np.abs(e[inner]), np.abs(e[inner + 1])
    curvature = left - 2 * mid + right
    shift = 0.5 * (left - right) / curvature
    t_peak = tau[inner] + shift * (tau[1] - tau[0])
    e_peak = mid - 0.25 * (left - right) * shift
    # at a peak of |e| = R e^{-s t} |cos(phase)| with tan(phase) = -s/wd: |cos| = sqrt(1-z^2)
    expected = r_end * np.exp(-s * t_peak) * math.sqrt(1 - mode.damping ** 2)
    np.testing.assert_allclose(e_peak, expected, rtol=1e-8)
    assert np.all(np.abs(e) <= r_end * np.exp(-s * tau) * (1 + 1e-9))
    assert axis.free_decay_bound(end, 1.0) == pytest.approx(r_end * math.exp(-s), rel=1e-12)
    assert wd > 0


@pytest.mark.parametrize('axis', [
    FlexibleAxis.from_modes([Mode(3.0, 0.05), Mode(11.0, 0.02)], participation=[1.0, 0.4]),
    FlexibleAxis.from_mass_chain([2.0, 0.5], [800.0, 300.0], [1.0, 0.2]),
], ids=['modes', 'mass_chain'])
def test_load_acceleration_is_the_derivative_of_the_load_velocity(axis):
    """q1'' = q0'' + e'' from the state equals a central difference of q0' + e' (exact sim)."""
    delta = 1e-5
    centres = np.linspace(0.013, 0.987, 40)  # during the move and shortly after
    times = np.sort(np.concatenate([[0.0], centres - delta, centres, centres + delta, [1.3]]))
    p, v, a = quintic(times, 0.0, 0.6, 0.8)
    result = axis.simulate(times, p, v, a, keep_states=True)
    load_velocity = v + result.deflection_rate
    at = np.searchsorted(times, centres)
    finite = (load_velocity[at + 1] - load_velocity[at - 1]) / (2 * delta)
    exact = a[at] + axis.deflection_acceleration(result.states[at], a[at])
    scale = np.max(np.abs(exact))
    assert scale > 1.0
    np.testing.assert_allclose(exact, finite, rtol=0, atol=1e-6 * scale)
    # one state at a time gives the same, and e'' = C_d A x + C_d B q0''
    row, feedthrough = axis.c_acceleration
    single = axis.deflection_acceleration(result.states[at[5]], a[at[5]])
    assert single == pytest.approx(row @ result.states[at[5]] + feedthrough * a[at[5]],
                                   rel=1e-12)


def test_validation():
    with pytest.raises(ValueError):
        FlexibleAxis.from_mass_chain([1.0], [100.0], [100.0])   # overdamped
    with pytest.raises(ValueError):
        FlexibleAxis.from_mass_chain([1.0, 2.0], [100.0], [0.0])
    with pytest.raises(ValueError):
        FlexibleAxis.from_modes([])
    with pytest.raises(ValueError):
        FlexibleAxis.from_modes([Mode(1.0)], [1.0, 2.0])
    axis = FlexibleAxis.from_modes([Mode(1.0)])
    with pytest.raises(ValueError):
        axis.simulate([0.0, 0.0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError):
        axis.step_matrices(0.0)
    result = axis.simulate([1.0], [0.0], [0.0], [0.0], x0=[1e-3, 0.0])
    assert result.deflection[0] == 1e-3
