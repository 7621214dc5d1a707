"""
Tests of vibration_shaping_ros.core.shapers against independent references.

References: THEORY.md section 4 (impulse values at 1 Hz, z = 0.1 and insensitivities at z = 0),
closed-form insensitivities of the undamped ZV / ZVD / ZVDD (|cos(pi r / 2)|^k <= vtol), and a
brute-force residual computed from the oscillator's impulse responses.
"""
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.linalg import expm

from vibration_shaping_ros.core.limits import Mode
from vibration_shaping_ros.core.shapers import (
    custom, ei, identity, mzv, Shaper, shaper_for_modes, SHAPER_NAMES, SHAPERS,
    three_hump_ei, two_hump_ei, zv, zvd, zvdd)

DAMPINGS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
FREQUENCIES = (0.3, 1.0, 7.5, 40.0)
EI_FAMILY = (('ei', ei, 1), ('2hump_ei', two_hump_ei, 2), ('3hump_ei', three_hump_ei, 3))


def brute_force_residual(shaper, frequency_hz, damping, samples=4000):
    """
    Compute the residual by superposing A_i e^{-s (t - t_i)} sin(wd (t - t_i)) after t_n.

    Returns (peak of the decay-compensated response over one period, envelope at t_n), both
    relative to a unit impulse's envelope at its own end (1).
    """
    omega = 2 * math.pi * frequency_hz
    s, wd = damping * omega, omega * math.sqrt(1 - damping ** 2)
    t_end = shaper.times[-1]
    t = t_end + np.linspace(0.0, 2 * math.pi / wd, samples, endpoint=False)
    u = t[:, None] - shaper.times[None, :]
    x = (shaper.amplitudes * np.exp(-s * u) * np.sin(wd * u)).sum(axis=1)
    peak = np.max(np.abs(x * np.exp(s * (t - t_end))))
    u_end = t_end - shaper.times
    x0 = np.sum(shaper.amplitudes * np.exp(-s * u_end) * np.sin(wd * u_end))
    v0 = np.sum(shaper.amplitudes * np.exp(-s * u_end)
                * (wd * np.cos(wd * u_end) - s * np.sin(wd * u_end)))
    envelope = math.hypot(x0, (v0 + s * x0) / wd)
    return peak, envelope


def state_space_residual(shaper, frequency_hz, damping):
    """Envelope at t_n of e'' + 2 z w e' + w^2 e = sum A_i wd delta(t - t_i), via expm."""
    omega = 2 * math.pi * frequency_hz
    s, wd = damping * omega, omega * math.sqrt(1 - damping ** 2)
    system = np.array([[0.0, 1.0], [-omega ** 2, -2 * s]])
    state, now = np.zeros(2), 0.0
    for amplitude, time in zip(shaper.amplitudes, shaper.times):
        state = expm(system * (time - now)) @ state
        state[1] += amplitude * wd
        now = time
    return math.hypot(state[0], (state[1] + s * state[0]) / wd)


def zeros_and_humps(shaper, design_hz, damping):
    """Local minima and maxima of V on a dense grid (independent of the design code)."""
    grid = design_hz * np.linspace(0.2, 3.0, 280001)
    values = shaper.residual_vibration(grid, damping)
    inner = np.arange(1, grid.size - 1)
    minima = inner[(values[inner] <= values[inner - 1]) & (values[inner] < values[inner + 1])]
    maxima = inner[(values[inner] >= values[inner - 1]) & (values[inner] > values[inner + 1])]
    return grid, values, minima, maxima


# --- reference impulses -------------------------------------------------------------------------
@pytest.mark.parametrize('factory, amplitudes, times', [
    (zv, [0.57829, 0.42171], [0.0, 0.50252]),
    (zvd, [0.33441, 0.48774, 0.17784], [0.0, 0.50252, 1.00504]),
    (mzv, [0.36513, 0.40749, 0.22738], [0.0, 0.37689, 0.75378]),
])
def test_reference_impulses_at_1hz_z01(factory, amplitudes, times):
    shaper = factory(Mode(1.0, 0.1))
    np.testing.assert_allclose(shaper.amplitudes, amplitudes, rtol=0, atol=6e-6)
    np.testing.assert_allclose(shaper.times, times, rtol=0, atol=6e-6)


@pytest.mark.parametrize('frequency', FREQUENCIES)
@pytest.mark.parametrize('damping', DAMPINGS)
def test_closed_forms_match_the_k_table(frequency, damping):
    mode = Mode(frequency, damping)
    k = math.exp(-damping * math.pi / math.sqrt(1 - damping ** 2))
    k_mzv = math.exp(-0.75 * damping * math.pi / math.sqrt(1 - damping ** 2))
    td = 1.0 / (frequency * math.sqrt(1 - damping ** 2))
    a = 1 - 1 / math.sqrt(2)
    expected = {
        zv: ([1, k], [0, td / 2]),
        zvd: ([1, 2 * k, k ** 2], [0, td / 2, td]),
        zvdd: ([1, 3 * k, 3 * k ** 2, k ** 3], [0, td / 2, td, 1.5 * td]),
        mzv: ([a, (math.sqrt(2) - 1) * k_mzv, a * k_mzv ** 2], [0, 0.375 * td, 0.75 * td]),
    }
    for factory, (amplitudes, times) in expected.items():
        shaper = factory(mode)
        amplitudes = np.asarray(amplitudes) / np.sum(amplitudes)
        np.testing.assert_allclose(shaper.amplitudes, amplitudes, rtol=1e-12)
        np.testing.assert_allclose(shaper.times, times, rtol=1e-12)
        assert shaper.is_positive


@pytest.mark.parametrize('frequency', FREQUENCIES)
@pytest.mark.parametrize('damping', DAMPINGS)
def test_zero_vibration_at_design(frequency, damping):
    mode = Mode(frequency, damping)
    for factory in (zv, mzv, zvd, zvdd):
        assert factory(mode).residual_vibration(frequency, damping) < 1e-12, factory.__name__


def test_durations_and_lengths():
    mode = Mode(2.0, 0.0)
    period = 0.5
    expected = [(zv, 2, 0.5), (mzv, 3, 0.75), (zvd, 3, 1.0), (zvdd, 4, 1.5), (ei, 3, 1.0),
                (two_hump_ei, 4, 1.5), (three_hump_ei, 5, 2.0)]
    for factory, count, periods in expected:
        shaper = factory(mode)
        assert len(shaper) == count
        assert shaper.duration == pytest.approx(periods * period, rel=1e-12)
        assert shaper.times[0] == 0.0
        assert np.all(np.diff(shaper.times) > 0)
        assert np.sum(shaper.amplitudes) == pytest.approx(1.0, abs=1e-12)


# --- insensitivity ------------------------------------------------------------------------------
@pytest.mark.parametrize('name, expected, rel', [
    ('zv', 0.064, 0.02), ('mzv', 0.103, 0.02), ('zvd', 0.287, 0.02), ('zvdd', 0.480, 0.02),
    ('ei', 0.40, 0.03), ('2hump_ei', 0.725, 0.02), ('3hump_ei', 0.964, 0.02),
])
@pytest.mark.parametrize('frequency', (1.0, 37.0))
def test_undamped_insensitivity_table(name, expected, rel, frequency):
    shaper = SHAPERS[name](Mode(frequency, 0.0), 0.05)
    assert shaper.insensitivity(0.05, frequency, 0.0) == pytest.approx(expected, rel=rel)


@pytest.mark.parametrize('factory, power', [(zv, 1), (zvd, 2), (zvdd, 3)])
@pytest.mark.parametrize('vtol', (0.01, 0.05, 0.2))
def test_insensitivity_matches_closed_form(factory, power, vtol):
    # Undamped: V = |cos(pi r / 2)|^power; contiguous band 1 +- (2 / pi) asin(vtol^(1/power)).
    # The dips of ZV near r = 3, 5, ... must not be counted (contiguous band only).
    expected = 4 / math.pi * math.asin(vtol ** (1 / power))
    shaper = factory(Mode(3.0, 0.0))
    assert shaper.insensitivity(vtol, 3.0, 0.0) == pytest.approx(expected, rel=1e-9)


def test_insensitivity_finds_narrow_excursions():
    # A long 2-impulse factor with a negative impulse puts narrow ripples (period 1 / 50 Hz,
    # up to +50 %) on the ZVD curve: the contiguous band ends at the first ripple above vtol.
    shaper = zvd(Mode(1.0, 0.0)).convolve(custom([1.25, -0.25], [0.0, 50.0]))
    vtol = 0.05
    grid_up = 1.0 + np.arange(1, 400001) * 1e-6
    grid_down = 1.0 - np.arange(1, 400001) * 1e-6
    upper = grid_up[np.argmax(shaper.residual_vibration(grid_up, 0.0) > vtol)]
    lower = grid_down[np.argmax(shaper.residual_vibration(grid_down, 0.0) > vtol)]
    band = shaper.insensitivity(vtol, 1.0, 0.0)
    assert band == pytest.approx(upper - lower, abs=3e-6)
    assert band < zvd(Mode(1.0, 0.0)).insensitivity(vtol, 1.0, 0.0) - 0.03


def test_insensitivity_edge_cases():
    assert identity().insensitivity(0.05, 1.0, 0.0) == 0.0
    assert identity().insensitivity(1.5, 1.0, 0.1) == math.inf
    # Evaluated at the wrong damping the ZV no longer reaches 5 %: no band at all.
    assert zv(Mode(1.0, 0.3)).insensitivity(0.05, 1.0, 0.0) == 0.0
    with pytest.raises(ValueError):
        zv(Mode(1.0)).insensitivity(0.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        zv(Mode(1.0)).insensitivity(0.05, -1.0, 0.0)


@pytest.mark.parametrize('damping', (0.05, 0.1, 0.2))
def test_damping_widens_bands_and_ei_beats_zvd(damping):
    mode = Mode(1.0, damping)
    ei_band = ei(mode).insensitivity(0.05, 1.0, damping)
    zvd_band = zvd(mode).insensitivity(0.05, 1.0, damping)
    assert ei_band > zvd_band > zv(mode).insensitivity(0.05, 1.0, damping)
    assert ei_band > ei(Mode(1.0, 0.0)).insensitivity(0.05, 1.0, 0.0)


# --- damped EI family ---------------------------------------------------------------------------
@pytest.mark.parametrize('vtol', (0.05, 0.1))
@pytest.mark.parametrize('damping', (0.05, 0.1, 0.2))
@pytest.mark.parametrize('name, factory, humps', EI_FAMILY)
def test_damped_ei_family_structure(name, factory, humps, damping, vtol):
    design = 2.5
    shaper = factory(Mode(design, damping), vtol)
    assert shaper.is_positive
    assert np.sum(shaper.amplitudes) == pytest.approx(1.0, abs=1e-12)
    grid, values, minima, maxima = zeros_and_humps(shaper, design, damping)
    zeros = grid[minima[values[minima] < 1e-3]]
    # The humps - 1 zeros strictly inside the band plus one at each end, around the design.
    below = zeros[zeros < design * (1 - 1e-4)]
    above = zeros[zeros > design * (1 + 1e-4)]
    at_design = zeros[np.abs(zeros / design - 1) <= 1e-4]
    side = (humps + 1) // 2
    assert below.size >= side and above.size >= side
    first, last = below[-side], above[side - 1]
    inside = (grid >= first) & (grid <= last)
    assert np.max(values[inside]) <= vtol + 1e-6
    peaks = grid[maxima[(grid[maxima] > first) & (grid[maxima] < last)]]
    assert peaks.size == humps
    assert np.all(np.abs(shaper.residual_vibration(peaks, damping) - vtol) < 1e-3)
    if humps % 2:   # EI, 3-hump EI: the middle hump sits on the design frequency
        assert abs(shaper.residual_vibration(design, damping) - vtol) < 1e-3
        assert at_design.size == 0
    else:           # 2-hump EI: the design frequency is a zero, as in the undamped design
        assert shaper.residual_vibration(design, damping) < 1e-9
        assert at_design.size == 1


@pytest.mark.parametrize('name, factory, humps', EI_FAMILY)
def test_ei_family_undamped_closed_forms_and_continuity(name, factory, humps):
    vtol = 0.05
    undamped = factory(Mode(1.0, 0.0), vtol)
    if name == 'ei':
        expected = [(1 + vtol) / 4, (1 - vtol) / 2, (1 + vtol) / 4]
    elif name == '2hump_ei':
        x = (vtol ** 2 * (math.sqrt(1 - vtol ** 2) + 1)) ** (1 / 3)
        a1 = (3 * x ** 2 + 2 * x + 3 * vtol ** 2) / (16 * x)
        expected = [a1, 0.5 - a1, 0.5 - a1, a1]
    else:
        a1 = (1 + 3 * vtol + 2 * math.sqrt(2 * vtol * (vtol + 1))) / 16
        a2 = (1 - vtol) / 4
        expected = [a1, a2, 1 - 2 * (a1 + a2), a2, a1]
    np.testing.assert_allclose(undamped.amplitudes, expected, rtol=1e-12)
    np.testing.assert_allclose(undamped.times, 0.5 * np.arange(len(expected)), rtol=1e-12)
    # A barely damped design stays next to the undamped one (no jump to another branch).
    nearly = factory(Mode(1.0, 1e-4), vtol)
    np.testing.assert_allclose(nearly.amplitudes, undamped.amplitudes, atol=2e-3)
    np.testing.assert_allclose(nearly.times, undamped.times, atol=2e-3)


def test_ei_vtol_is_used_and_validated():
    mode = Mode(4.0, 0.1)
    for vtol in (0.02, 0.05, 0.1):
        assert ei(mode, vtol).residual_vibration(4.0, 0.1) == pytest.approx(vtol, abs=1e-9)
    for bad in (0.0, -0.1, 1.0, float('nan')):
        with pytest.raises(ValueError):
            ei(mode, bad)


def test_ei_design_fails_loudly_where_the_structure_does_not_exist():
    with pytest.raises(RuntimeError):
        three_hump_ei(Mode(1.0, 0.5))


# --- residual vibration against brute force ------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(frequency=st.floats(0.2, 50.0), damping=st.floats(0.0, 0.6),
       design_ratio=st.floats(0.5, 2.0), design_damping=st.sampled_from((0.0, 0.05, 0.2)),
       name=st.sampled_from(tuple(SHAPERS)))
def test_residual_matches_impulse_response_superposition(frequency, damping, design_ratio,
                                                         design_damping, name):
    shaper = SHAPERS[name](Mode(frequency * design_ratio, design_damping), 0.05)
    value = shaper.residual_vibration(frequency, damping)
    peak, envelope = brute_force_residual(shaper, frequency, damping)
    assert value == pytest.approx(envelope, rel=1e-9, abs=1e-12)
    assert value == pytest.approx(peak, rel=1e-5, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(data=st.lists(st.tuples(st.floats(-1.0, 2.0), st.floats(0.0, 2.0)), min_size=1,
                     max_size=6),
       frequency=st.floats(0.1, 10.0), damping=st.floats(0.0, 0.5))
def test_residual_of_custom_shapers_matches_state_space(data, frequency, damping):
    amplitudes = [a for a, _ in data]
    if abs(sum(amplitudes)) < 0.1:
        amplitudes[0] += 1.0
    shaper = custom(amplitudes, [t for _, t in data])
    expected = state_space_residual(shaper, frequency, damping)
    assert shaper.residual_vibration(frequency, damping) == pytest.approx(
        expected, rel=1e-7, abs=1e-10)


def test_residual_vectorised_and_unshaped_is_one():
    shaper = zvd(Mode(2.0, 0.1))
    frequencies = np.array([[0.5, 1.0], [2.0, 4.0]])
    values = shaper.residual_vibration(frequencies, 0.1)
    assert values.shape == (2, 2)
    for index in np.ndindex(2, 2):
        assert values[index] == pytest.approx(
            shaper.residual_vibration(float(frequencies[index]), 0.1), rel=1e-12, abs=1e-15)
    assert isinstance(shaper.residual_vibration(2.0, 0.1), float)
    np.testing.assert_allclose(identity().residual_vibration(frequencies, 0.3), 1.0)
    assert shaper.residual_vibration(0.0, 0.1) == pytest.approx(1.0)


# --- convolution and multi-mode -----------------------------------------------------------------
def test_multi_mode_shaper_cancels_each_mode():
    modes = [Mode(2.0, 0.05), Mode(7.3, 0.1), Mode(19.0, 0.0)]
    for name in ('zv', 'mzv', 'zvd', 'zvdd'):
        shaper = shaper_for_modes(name, modes)
        singles = [SHAPERS[name](mode, 0.05) for mode in modes]
        assert shaper.duration == pytest.approx(sum(s.duration for s in singles), rel=1e-12)
        assert np.sum(shaper.amplitudes) == pytest.approx(1.0, abs=1e-12)
        assert shaper.times[0] == 0.0 and np.all(np.diff(shaper.times) >= 0)
        assert len(shaper) == np.prod([len(s) for s in singles])
        for mode in modes:
            assert shaper.residual_vibration(mode.frequency_hz, mode.damping) < 1e-12


def test_multi_mode_ei_keeps_vtol_per_mode():
    modes = [Mode(3.0, 0.05), Mode(11.0, 0.1)]
    shaper = shaper_for_modes('ei', modes, vtol=0.05)
    for mode in modes:
        assert shaper.residual_vibration(mode.frequency_hz, mode.damping) <= 0.05 + 1e-9


def test_convolution_products_and_merging():
    a = custom([0.2, 0.5, 0.3], [0.0, 0.1, 0.4])
    b = custom([0.6, 0.4], [0.0, 0.3])
    product = a.convolve(b)
    # Brute force: every pair, times 0.1 + 0.3 and 0.4 + 0.0 coincide.
    pairs = {}
    for amp_a, t_a in zip(a.amplitudes, a.times):
        for amp_b, t_b in zip(b.amplitudes, b.times):
            key = round(t_a + t_b, 9)
            pairs[key] = pairs.get(key, 0.0) + amp_a * amp_b
    np.testing.assert_allclose(product.times, sorted(pairs), atol=1e-12)
    np.testing.assert_allclose(product.amplitudes, [pairs[k] for k in sorted(pairs)],
                               atol=1e-15)
    assert len(product) == 5
    reverse = b.convolve(a)
    np.testing.assert_allclose(reverse.amplitudes, product.amplitudes, atol=1e-15)
    np.testing.assert_allclose(reverse.times, product.times, atol=1e-15)
    # Transfer functions multiply: V(a * b) = V(a) V(b) at the same (f, z).
    frequencies = np.linspace(0.1, 12.0, 50)
    np.testing.assert_allclose(product.residual_vibration(frequencies, 0.07),
                               a.residual_vibration(frequencies, 0.07)
                               * b.residual_vibration(frequencies, 0.07), rtol=1e-10)
    # ZV twice is the undamped ZVD (binomial amplitudes once the middle impulses merge).
    twice = zv(Mode(1.0)).convolve(zv(Mode(1.0)))
    np.testing.assert_allclose(twice.amplitudes, zvd(Mode(1.0)).amplitudes, atol=1e-15)
    assert a.convolve(identity()) == a
    assert identity().convolve(a) == a


def test_shaper_for_modes_none_empty_and_names():
    assert shaper_for_modes('none', [Mode(1.0)]) == identity()
    assert shaper_for_modes('zvd', []) == identity()
    assert shaper_for_modes('zvd', [Mode(2.0, 0.1)]) == zvd(Mode(2.0, 0.1))
    assert SHAPER_NAMES == ('none', 'zv', 'mzv', 'zvd', 'zvdd', 'ei', '2hump_ei', '3hump_ei')
    with pytest.raises(ValueError, match='zvd'):
        shaper_for_modes('zvdx', [Mode(1.0)])


# --- validation ---------------------------------------------------------------------------------
def test_shaper_validation():
    with pytest.raises(ValueError):
        Shaper(np.array([0.5, float('nan')]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError):
        Shaper(np.array([0.5, 0.5]), np.array([0.0, float('inf')]))
    with pytest.raises(ValueError):
        Shaper(np.array([0.5, 0.5]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(ValueError):
        Shaper(np.array([]), np.array([]))
    with pytest.raises(ValueError, match='sorted'):
        Shaper(np.array([0.5, 0.5]), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match='first'):
        Shaper(np.array([0.5, 0.5]), np.array([0.1, 1.0]))
    with pytest.raises(ValueError, match='sum'):
        Shaper(np.array([0.5, 0.6]), np.array([0.0, 1.0]))
    shaper = Shaper(np.array([0.5, 0.5]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError):
        shaper.amplitudes[0] = 2.0
    with pytest.raises(ValueError):
        shaper.residual_vibration(-1.0, 0.0)
    with pytest.raises(ValueError):
        shaper.residual_vibration(1.0, 1.0)


def test_custom_sorts_shifts_normalises_and_rejects():
    shaper = custom([2.0, 1.0, 1.0], [1.5, 0.5, 1.0])
    np.testing.assert_allclose(shaper.times, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(shaper.amplitudes, [0.25, 0.25, 0.5])
    assert not custom([1.5, -0.5], [0.0, 1.0]).is_positive
    with pytest.raises(ValueError, match='zero'):
        custom([1.0, -1.0], [0.0, 1.0])
    with pytest.raises(ValueError):
        custom([0.0, 0.0], [0.0, 1.0])
    with pytest.raises(ValueError):
        custom([1.0, float('nan')], [0.0, 1.0])
    with pytest.raises(ValueError):
        custom([1.0], [float('nan')])
    with pytest.raises(ValueError):
        custom([1.0, 2.0], [0.0])
