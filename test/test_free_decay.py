"""Tests of the free-decay window finder (core/free_decay.py)."""
import math

import numpy as np
import pytest

from vibration_shaping_ros.core.free_decay import free_decay_windows, rests_after_motion
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner

LIMITS = JointLimits(max_velocity=1.5, max_acceleration=6.0, max_jerk=80.0)


def setpoint_stream(moves, period=2e-3, end=9.0, seed=3):
    """Return the setpoints (t, p, v, a) of a joint moving through `moves`, jittered."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, end, period) + rng.uniform(-0.3e-3, 0.3e-3, int(math.ceil(end / period)))
    p = np.zeros_like(t)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for motion in moves:
        after = t >= motion.start_time
        p[after], v[after], a[after] = motion.evaluate(t[after])[:3]
    return t, p, v, a


def two_moves():
    planner = MotionPlanner('damped_jerk', LIMITS, (Mode(4.0, 0.05),))
    first = planner.plan(0.0, 1.0, 0.5)
    second = planner.plan(1.0, 0.2, 4.0)
    assert first.end_time < 4.0
    return first, second


def test_rests_start_where_the_setpoint_comes_to_rest_and_end_at_the_next_motion():
    first, second = two_moves()
    t, p, v, a = setpoint_stream([first, second])
    rests = rests_after_motion(t, p, v, a)
    # the initial rest is no free decay; after each move: from its first setpoint at rest
    assert len(rests) == 2
    assert rests[0][0] == t[np.searchsorted(t, first.end_time)]
    assert rests[0][1] == t[np.searchsorted(t, second.start_time) - 1]
    assert rests[1] == (t[np.searchsorted(t, second.end_time)], math.inf)
    # the same from positions only (a position-only stream), and with rounding on the holds
    rounded = p + np.where(v == 0.0, 1e-13, 0.0) * np.sin(np.arange(len(p)))
    assert rests_after_motion(t, rounded) == rests
    assert rests_after_motion(t, p, [], None) == rests


def test_no_motion_no_rest_and_bad_input():
    t = np.arange(0.0, 2.0, 1e-3)
    assert rests_after_motion(t, np.full_like(t, 0.3), np.zeros_like(t)) == []
    assert rests_after_motion(t[:1], t[:1]) == []
    with pytest.raises(ValueError, match='strictly increasing'):
        rests_after_motion(t[::-1], t)
    with pytest.raises(ValueError, match='positions'):
        rests_after_motion(t, t[:-1])


def test_windows_are_cut_from_the_signal_and_short_ones_skipped():
    first, second = two_moves()
    t, p, v, a = setpoint_stream([first, second])
    rests = rests_after_motion(t, p, v, a)
    signal_t = np.arange(0.0, 9.5, 1e-3)
    signal = np.cos(signal_t)
    decay = free_decay_windows(signal_t, signal, rests, min_duration=2.0, min_samples=64)
    assert len(decay.windows) == 2 and decay.skipped == ()
    for (times, values), (start, end), rest in zip(decay.windows, decay.intervals, rests):
        assert times[0] >= rest[0] and times[0] - rest[0] < 1e-3
        assert times[-1] <= rest[1] and (rest[1] == math.inf or rest[1] - times[-1] < 1e-3)
        assert (start, end) == (times[0], times[-1])
        np.testing.assert_array_equal(values, np.cos(times))
    assert decay.windows[1][0][-1] == signal_t[-1]  # the last rest lasts to the signal's end
    # a signal sampled at the setpoints' instants: a window holds the rest's first and last
    decay = free_decay_windows(t, np.cos(t), rests, min_duration=2.0, min_samples=64)
    assert decay.windows[0][0][0] == rests[0][0] and decay.windows[0][0][-1] == rests[0][1]
    assert decay.windows[1][0][0] == rests[1][0] and decay.windows[1][0][-1] == t[-1]
    # a longer minimum skips the first rest (about 2.4 s) with a reason naming it
    decay = free_decay_windows(signal_t, signal, rests, min_duration=3.0, min_samples=64)
    assert len(decay.windows) == 1 and len(decay.skipped) == 1
    assert decay.skipped[0].startswith(f'the rest from {rests[0][0]:.3f} s')
    assert 'shorter than 3 s' in decay.skipped[0]
    decay = free_decay_windows(signal_t[::400], signal[::400], rests, min_duration=1.0,
                               min_samples=64)
    assert decay.windows == () and all('fewer than 64' in text for text in decay.skipped)
    # `start` cuts the windows that begin earlier and drops those that end before it
    decay = free_decay_windows(signal_t, signal, rests, min_duration=1.0, min_samples=64,
                               start=5.0)
    assert len(decay.windows) == 1 and decay.windows[0][0][0] >= 5.0
    decay = free_decay_windows(signal_t, signal, rests, min_duration=1.0, min_samples=64,
                               start=2.5)
    assert len(decay.windows) == 2 and decay.windows[0][0][0] >= 2.5
