"""The notch and inverse-model filters against scipy.signal (freqs, step, lsim)."""
import math

import numpy as np
import pytest
import scipy.signal

from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.iir_filters import InverseModelFilter, NotchFilter
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner

MODE = Mode(2.0, 0.05)
LIMITS = JointLimits(1.0, 4.0, 40.0)


def _filters():
    return [NotchFilter(MODE, 1.0), NotchFilter(MODE, 4.0),
            InverseModelFilter(MODE, 0.01, 0.02)]


@pytest.mark.parametrize('flt', _filters(), ids=['notch-q1', 'notch-q4', 'inverse'])
def test_transfer_matches_scipy_freqs(flt):
    frequencies = np.linspace(0.0, 10.0, 401)
    _, expected = scipy.signal.freqs(flt.numerator, flt.denominator, 2 * np.pi * frequencies)
    assert np.allclose(flt.transfer(frequencies), expected, rtol=1e-12, atol=1e-12)
    assert flt.transfer(0.0) == pytest.approx(1.0)


def test_notch_zero_and_inverse_model_cancels_the_mode():
    assert abs(NotchFilter(MODE, 2.0).transfer(MODE.frequency_hz)) < 1e-12
    inverse = InverseModelFilter(MODE, 0.01, 0.02)
    s = 2j * np.pi * np.linspace(0.1, 20.0, 50)
    w, z = MODE.omega, MODE.damping
    plant = w * w / (s * s + 2 * z * w * s + w * w)
    expected = 1.0 / ((1 + 0.01 * s) * (1 + 0.02 * s))
    assert np.allclose(inverse.transfer(s.imag / (2 * np.pi)) * plant, expected, rtol=1e-12)


@pytest.mark.parametrize('flt', _filters(), ids=['notch-q1', 'notch-q4', 'inverse'])
def test_step_response_matches_scipy_step(flt):
    times = np.linspace(0.0, 3.0, 301)
    _, expected = scipy.signal.step((flt.numerator, flt.denominator), T=times)
    assert np.allclose(flt.step_response(times), expected, atol=1e-9)
    assert flt.step_response(np.array([-0.1]))[0] == 0.0


@pytest.mark.parametrize('flt', _filters(), ids=['notch-q1', 'notch-q4', 'inverse'])
def test_apply_matches_lsim_on_a_fine_grid(flt):
    motion = MotionPlanner('ruckig', LIMITS).plan(0.2, 1.0)
    times = np.arange(0.0, motion.end_time + 2.0, 2e-4)
    states = motion.evaluate(times)
    result = flt.apply(motion, times)
    system = (flt.numerator, flt.denominator)
    # F commutes with d/dt: the filtered velocity (acceleration) is F applied to v (a).
    _, position, _ = scipy.signal.lsim(system, states[0] - 0.2, times)
    _, velocity, _ = scipy.signal.lsim(system, states[1], times)
    _, acceleration, _ = scipy.signal.lsim(system, states[2], times)
    assert np.allclose(result[0], position + 0.2, atol=2e-6)
    assert np.allclose(result[1], velocity, atol=2e-5)
    scale = np.max(np.abs(acceleration))
    assert np.allclose(result[2], acceleration, atol=2e-4 * scale)
    # Unit static gain: the same end point, reached after the filter's tail has decayed.
    late = flt.apply(motion, np.append(times, motion.end_time + 20.0))
    assert late[0, -1] == pytest.approx(1.0, abs=1e-9)


def test_apply_is_exact_for_a_polynomial_motion_whatever_the_grid():
    # A quintic move is its own quintic Hermite rebuild: coarse and fine grids agree exactly.
    motion = MotionPlanner('quintic', LIMITS).plan(0.0, 0.5)
    fine = np.linspace(0.0, motion.end_time, 2001)
    coarse = fine[::40]
    flt = NotchFilter(MODE, 2.0)
    assert np.allclose(flt.apply(motion, coarse), flt.apply(motion, fine)[:, ::40],
                       rtol=1e-9, atol=1e-9)


def test_inverse_model_output_leaves_almost_no_residual():
    motion = MotionPlanner('quintic', LIMITS).plan(0.0, 0.5)
    flt = InverseModelFilter(MODE, 0.005, 0.005)
    times = np.arange(0.0, motion.end_time + 0.2, 1e-4)
    filtered = flt.apply(motion, times)
    axis = FlexibleAxis.from_modes([MODE])
    raw = axis.simulate(times, *motion.evaluate(times)[:3])
    shaped = axis.simulate(times, *filtered)
    assert np.sum(axis.residual_envelope(shaped.state)) < 0.01 * np.sum(
        axis.residual_envelope(raw.state))


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        NotchFilter(MODE, 0.0)
    with pytest.raises(ValueError):
        InverseModelFilter(MODE, -1.0, 0.01)
    motion = MotionPlanner('ruckig', LIMITS).plan(0.0, 1.0)
    with pytest.raises(ValueError):
        NotchFilter(MODE).apply(motion, np.array([0.5, 1.0]))
    with pytest.raises(ValueError):
        NotchFilter(MODE).apply(motion, np.array([0.0, 0.0]))
    assert math.isclose(abs(NotchFilter(MODE, 1.0).transfer(1e6)), 1.0, rel_tol=1e-6)
