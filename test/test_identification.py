"""Tests of the modal identification from free decays (core/identification.py)."""
import math

import numpy as np
import pytest
import scipy.signal

from vibration_shaping_ros.core import identification
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.identification import (
    IdentificationError, IdentifiedMode, identify)
from vibration_shaping_ros.core.limits import Mode


def jittered(rng, duration, rate=1000.0, jitter=1e-4):
    """Nominal instants k / rate plus clipped Gaussian jitter, starting at 0."""
    n = int(round(duration * rate))
    offsets = np.clip(rng.normal(0.0, jitter, n), -0.4 / rate, 0.4 / rate)
    offsets[0] = 0.0
    return np.arange(n) / rate + offsets


def modal_decay(modes, amplitudes, phases, tau, signal='position'):
    """
    Free decay of FlexibleAxis.from_modes from e_k = A_k e^{-s t} cos(wd t + phi_k).

    The acceleration is the rate output of the free response from A x0 (e'' exactly).
    """
    axis = FlexibleAxis.from_modes(modes)
    state = np.zeros(2 * len(modes))
    for k, (mode, amp, phase) in enumerate(zip(modes, amplitudes, phases)):
        state[2 * k] = amp * math.cos(phase)
        state[2 * k + 1] = -amp * (mode.decay_rate * math.cos(phase)
                                   + mode.damped_omega * math.sin(phase))
    if signal == 'position':
        return axis.free_response(state, tau)[0]
    return axis.free_response(axis.a @ state, tau)[1]


def closed_form(tau, terms, offset=0.0):
    """Hand-written sum of damped cosines: terms (f Hz, z, A, phi)."""
    y = np.full(len(tau), offset)
    for f, z, amp, phase in terms:
        w = 2 * math.pi * f
        y += amp * np.exp(-z * w * tau) * np.cos(w * math.sqrt(1 - z * z) * tau + phase)
    return y


THREE = (Mode(2.0, 0.01), Mode(9.0, 0.05), Mode(35.0, 0.1))


@pytest.mark.parametrize('signal', ['position', 'acceleration'])
@pytest.mark.parametrize('modes, amplitudes, phases', [
    ((Mode(10.0, 0.02),), (1.0,), (0.3,)),
    ((Mode(5.0, 0.02), Mode(17.0, 0.05)), (0.7, 0.3), (-1.0, 2.0)),
    (THREE, (0.6, 0.3, 0.1), (0.5, -2.5, 1.5)),
])
def test_noiseless_decays_are_recovered_exactly(signal, modes, amplitudes, phases):
    tau = jittered(np.random.default_rng(3), 3.0)
    values = modal_decay(modes, amplitudes, phases, tau, signal)
    result = identify([(5.0 + tau, values)], signal=signal)
    assert len(result.modes) == len(modes)
    for got, mode, share, phase in zip(result.modes, modes, amplitudes, phases):
        assert got.frequency_hz == pytest.approx(mode.frequency_hz, rel=1e-8)
        assert got.damping == pytest.approx(mode.damping, rel=1e-6)
        # shares and phases are the deflection's for both signal types
        assert got.share == pytest.approx(share / sum(amplitudes), abs=1e-8)
        assert math.cos(got.phase - phase) == pytest.approx(1.0, abs=1e-12)
    fit = result.fits[0]
    assert (fit.start, fit.end) == (5.0, 5.0 + tau[-1])
    assert np.max(np.abs(fit.response(5.0 + tau) - values)) < 1e-8 * np.max(np.abs(values))
    assert result.snr_db > 100.0 and result.windows == 1


def test_mass_chain_free_decay_from_lsim_gives_the_chain_eigenvalues():
    """Independent reference: scipy lsim of a hand-built 2-mass chain, eigenvalues by numpy."""
    m, k, d = np.array([1.0, 0.5]), np.array([4000.0, 3000.0]), np.array([2.0, 1.0])
    stiff = np.array([[k[0] + k[1], -k[1]], [-k[1], k[1]]])
    damp = np.array([[d[0] + d[1], -d[1]], [-d[1], d[1]]])
    a = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-stiff / m[:, None], -damp / m[:, None]]])
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag > 0]
    truth = sorted((abs(x) / (2 * math.pi), -x.real / abs(x)) for x in lam)
    t = np.arange(3000) / 1000.0
    system = (a, np.zeros((4, 1)), np.array([[0.0, 1.0, 0.0, 0.0]]), np.zeros((1, 1)))
    _, y, _ = scipy.signal.lsim(system, np.zeros(len(t)), t, X0=[0.01, 0.02, 0.0, 0.0])
    result = identify([(t, y)])
    assert len(result.modes) == 2
    for got, (f, z) in zip(result.modes, truth):
        assert got.frequency_hz == pytest.approx(f, rel=1e-7)
        assert got.damping == pytest.approx(z, rel=1e-5)


def test_closed_form_with_an_offset():
    """Hand-written damped cosines on a constant (sensor bias): offset and modes exact."""
    tau = jittered(np.random.default_rng(4), 2.5)
    terms = [(3.0, 0.04, 0.8, 1.0), (23.0, 0.02, 0.2, -0.4)]
    values = closed_form(tau, terms, offset=0.37)
    result = identify([(tau, values)], signal='acceleration', band=(1.0, 60.0))
    fit = result.fits[0]
    assert fit.offset == pytest.approx(0.37, abs=1e-9)
    assert fit.amplitudes == pytest.approx([0.8, 0.2], abs=1e-9)
    assert [m.frequency_hz for m in result.modes] == pytest.approx([3.0, 23.0], rel=1e-9)
    dense = np.linspace(0.0, 3.0, 777)
    assert np.max(np.abs(fit.response(dense) - closed_form(dense, terms, 0.37))) < 1e-8
    # the acceleration's amplitudes are divided by w^2 for the (deflection) shares
    defl = np.array([0.8 / (2 * math.pi * 3.0) ** 2, 0.2 / (2 * math.pi * 23.0) ** 2])
    assert [m.share for m in result.modes] == pytest.approx(defl / defl.sum(), rel=1e-8)


def test_position_and_acceleration_of_one_motion_give_the_same_modes():
    tau = jittered(np.random.default_rng(5), 3.0)
    modes, amps, phases = (Mode(4.0, 0.03), Mode(15.0, 0.06)), (0.7, 0.3), (0.2, 2.9)
    pos = identify([(tau, modal_decay(modes, amps, phases, tau, 'position'))])
    acc = identify([(tau, modal_decay(modes, amps, phases, tau, 'acceleration'))],
                   signal='acceleration')
    for p, a in zip(pos.modes, acc.modes):
        assert a.frequency_hz == pytest.approx(p.frequency_hz, rel=1e-9)
        assert a.damping == pytest.approx(p.damping, rel=1e-7)
        assert a.share == pytest.approx(p.share, abs=1e-8)
        assert math.cos(a.phase - p.phase) == pytest.approx(1.0, abs=1e-12)


def noisy(modes, amplitudes, rng, duration=3.0, noise=0.01, signal='position'):
    tau = jittered(rng, duration)
    phases = rng.uniform(-math.pi, math.pi, len(modes))
    clean = modal_decay(modes, amplitudes, phases, tau, signal)
    scale = np.sum(amplitudes) if signal == 'position' else np.sum(
        [a * m.omega ** 2 for a, m in zip(amplitudes, modes)])
    return tau, clean + noise * scale * rng.standard_normal(len(tau))


@pytest.mark.parametrize('modes, amplitudes, signal, seed', [
    ((Mode(10.0, 0.02),), (1.0,), 'position', 11),
    ((Mode(10.0, 0.05),), (1.0,), 'acceleration', 12),
    ((Mode(5.0, 0.02), Mode(17.0, 0.05)), (0.7, 0.3), 'position', 13),
    (THREE, (0.6, 0.3, 0.1), 'acceleration', 14),
])
def test_noisy_accuracy(modes, amplitudes, signal, seed):
    """1 % noise, 3 s at 1 kHz, jittered: looser than the benchmark's targets."""
    tau, values = noisy(modes, amplitudes, np.random.default_rng(seed), signal=signal)
    result = identify([(tau, values)], signal=signal, bootstrap=20)
    assert len(result.modes) == len(modes)
    assert 35.0 < result.snr_db < 45.0                          # peak SNR 100 = 40 dB
    for got, mode in zip(result.modes, modes):
        assert got.frequency_hz == pytest.approx(mode.frequency_hz, rel=3e-3)
        assert got.damping == pytest.approx(mode.damping, rel=0.15, abs=0.003)
        assert 0.0 < got.frequency_std_hz < 3e-3 * mode.frequency_hz
        assert 0.0 < got.damping_std < 0.15 * mode.damping + 0.003


def test_several_windows_combine_and_their_spread_is_the_std_across_windows():
    mode = Mode(8.0, 0.03)
    rng = np.random.default_rng(21)
    windows = []
    for w in range(4):
        tau, values = noisy((mode,), (rng.uniform(0.5, 1.5),), rng, duration=2.5, noise=0.03)
        windows.append((10.0 * w + tau, values))
    result = identify(windows)
    assert result.windows == 4 and len(result.fits) == 4 and len(result.modes) == 1
    got = result.modes[0]
    singles = [identify([window], bootstrap=0).modes[0] for window in windows]
    # each window's own fit, started at the joint estimate, is that window's optimum
    assert got.frequency_std_hz == pytest.approx(
        np.std([s.frequency_hz for s in singles], ddof=1), rel=1e-4)
    assert got.damping_std == pytest.approx(np.std([s.damping for s in singles], ddof=1),
                                            rel=1e-4)
    assert abs(got.frequency_hz - 8.0) < 4 * got.frequency_std_hz / 2
    assert abs(got.damping - 0.03) < 4 * got.damping_std / 2
    assert [fit.start for fit in result.fits] == [0.0, 10.0, 20.0, 30.0]


def test_a_mode_missing_from_a_window_is_spread_over_the_windows_holding_it():
    rng = np.random.default_rng(22)
    both = (Mode(5.0, 0.02), Mode(17.0, 0.05))
    a, c = (noisy(both, amps, rng) for amps in ((0.7, 0.3), (0.5, 0.5)))
    b = noisy(both[:1], (1.0,), rng)                       # the 17 Hz mode is not excited
    result = identify([a, b, c])
    singles = [identify([w], bootstrap=0).modes for w in (a, b, c)]
    assert [len(s) for s in singles] == [2, 1, 2]
    assert result.modes[0].frequency_std_hz == pytest.approx(
        np.std([s[0].frequency_hz for s in singles], ddof=1), rel=1e-3)
    assert result.modes[1].frequency_std_hz == pytest.approx(
        np.std([singles[0][1].frequency_hz, singles[2][1].frequency_hz], ddof=1), rel=1e-3)
    # held by one window only: that window's bootstrap, as identify([a]) reports it
    alone = identify([a, b]).modes[1]
    assert alone.frequency_std_hz == pytest.approx(identify([a]).modes[1].frequency_std_hz,
                                                   rel=0.05)


def test_bootstrap_spread_matches_the_observed_spread():
    """
    One window: the residual bootstrap std within a factor 4/3 of the std over 30 trials.

    (The std of a std over 30 trials is ~13 %: 4/3 is a 2.5-sigma band; 1.06 and 1.09 here.)
    """
    mode = Mode(10.0, 0.03)
    rng = np.random.default_rng(31)
    estimates, spreads = [], []
    for trial in range(30):
        tau, values = noisy((mode,), (1.0,), rng, duration=1.5, noise=0.03)
        got = identify([(tau, values)], band=(2.0, 100.0), bootstrap=50, seed=trial).modes[0]
        estimates.append((got.frequency_hz, got.damping))
        spreads.append((got.frequency_std_hz, got.damping_std))
    observed = np.std(estimates, axis=0, ddof=1)
    ratio = np.mean(spreads, axis=0) / observed
    assert np.all((0.75 < ratio) & (ratio < 4.0 / 3.0)), ratio


@pytest.mark.parametrize('decay_test', [True, False])
def test_noise_alone_is_refused_and_one_noisy_mode_gains_no_extra_mode(decay_test, monkeypatch):
    """Both guards hold alone: the information criterion, and the decay's significance."""
    if not decay_test:
        monkeypatch.setattr(identification, 'DECAY_SIGNIFICANCE', -math.inf)
    options = {'bootstrap': 0, 'min_share': 0.0}
    t = np.arange(3000) / 1000.0
    for seed in range(4):
        with pytest.raises(IdentificationError, match='no decaying mode'):
            identify([(t, np.random.default_rng(seed).standard_normal(len(t)))], **options)
        tau, values = noisy((Mode(12.0, 0.04),), (1.0,), np.random.default_rng(seed))
        assert len(identify([(tau, values)], **options).modes) == 1


def test_a_weak_window_is_left_out_with_its_reason():
    """A window with little vibration (after a well-shaped move) does not refuse the others."""
    mode = Mode(10.0, 0.02)
    rng = np.random.default_rng(71)
    strong = [noisy((mode,), (1.0,), rng) for _ in range(2)]
    strong[1] = (strong[1][0] + 20.0, strong[1][1])
    tau, values = noisy((mode,), (0.02,), rng, noise=0.5)  # the same noise, 2 % of the decay
    alone = identify(strong)
    result = identify([strong[0], (tau + 10.0, values), strong[1]])
    assert result.windows == 2 and result.used == (0, 2) and len(result.skipped) == 1
    assert result.skipped[0].startswith('window 1: peak SNR') and 'below min_snr_db' in (
        result.skipped[0])
    assert [(fit.start, fit.end) for fit in result.fits] == [
        (w[0][0], w[0][-1]) for w in strong]
    assert result.modes == alone.modes  # exactly what the strong windows give on their own
    assert alone.skipped == ()


def test_two_modes_20_percent_apart_are_resolved_in_10_periods():
    modes = (Mode(10.0 / 3.0, 0.02), Mode(4.0, 0.03))
    tau, values = noisy(modes, (0.5, 0.5), np.random.default_rng(51))
    result = identify([(tau, values)], bootstrap=0)
    assert [m.frequency_hz for m in result.modes] == pytest.approx([10.0 / 3.0, 4.0], rel=3e-3)


def test_refusals_say_why():
    t = np.arange(3000) / 1000.0
    good = closed_form(t, [(10.0, 0.02, 1.0, 0.0)])
    cases = [
        ([], 'no window'),
        ([(t[:40], good[:40])], '40 samples, at least'),
        ([(t, np.where(t > 1.0, np.nan, good))], 'non-finite'),
        ([(t, np.where(t > 1.0, np.inf, good))], 'non-finite'),
        ([(np.where(t > 1.0, 0.5, t), good)], 'not strictly increasing'),
        ([(t[:1500], good[:1500])], 'shorter than 2 periods'),
        ([(t[::5], good[::5])], r"sampling rate 200 Hz is below 2.5 x the band's upper edge "
                                r'100 Hz: lower'),
        # 1 kHz, but 2.4 s of it lost: the reason names the gap
        ([(np.r_[t[:300], t[2700:]], np.r_[good[:300], good[2700:]])],
         r'samples lost: its median step is 1 ms, but 2.4 s pass without one from 0.299 s\)'),
        ([(t, np.full(len(t), 0.3))], 'no decaying mode'),
        ([(t, closed_form(t, [(10.0, -0.01, 1.0, 0.0)]))], 'no decaying mode'),
        ([(t, good), (t[:10], good[:10])], 'window 1: 10 samples'),
        ([(t, good[:-1])], '3000 times but 2999 values'),
    ]
    for windows, reason in cases:
        with pytest.raises(IdentificationError, match=reason):
            identify(windows, band=(1.0, 100.0))
    hum = closed_form(t, [(50.0, 0.0, 1.0, 0.3)])
    hum += 0.01 * np.random.default_rng(62).standard_normal(len(t))
    with pytest.raises(IdentificationError, match='no decaying mode'):   # sustained: no mode
        identify([(t, hum)])
    with pytest.raises(IdentificationError, match='at most 39.99 Hz'):
        identify([(t[::10] * 1.0001, good[::10])], band=(1.0, 40.0))
    noisy_t, noisy_y = noisy((Mode(10.0, 0.02),), (1.0,), np.random.default_rng(61))
    with pytest.raises(IdentificationError, match='peak SNR 4.* below min_snr_db = 60'):
        identify([(noisy_t, noisy_y)], min_snr_db=60.0)
    with pytest.raises(IdentificationError,
                       match=r'window 1: peak SNR 4.* dB \(and every other window\)'):
        identify([(noisy_t, noisy_y + 0.05 * np.random.default_rng(63).standard_normal(
            len(noisy_t))), (noisy_t + 10.0, noisy_y)], min_snr_db=60.0)  # the best one named
    for options, reason in [({'signal': 'velocity'}, 'signal must be'),
                            ({'band': (5.0, 2.0)}, 'band must satisfy'),
                            ({'max_modes': 0}, 'max_modes'),
                            ({'bootstrap': -1}, 'bootstrap')]:
        with pytest.raises(IdentificationError, match=reason):
            identify([(t, good)], **options)
    assert issubclass(IdentificationError, ValueError)


def test_results_are_deterministic_and_modes_convert():
    tau, values = noisy((Mode(10.0, 0.02),), (1.0,), np.random.default_rng(71), duration=2.0)
    first = identify([(tau, values)], band=(2.0, 100.0), bootstrap=30, seed=3)
    assert first == identify([(tau, values)], band=(2.0, 100.0), bootstrap=30, seed=3)
    mode = first.modes[0]
    assert isinstance(mode, IdentifiedMode)
    assert mode.mode() == Mode(mode.frequency_hz, mode.damping)
