"""
Tests of core/synchronization.py: phase-synchronised motions and the path deviation.

References: the straight line (each joint's position against the lead's, sampled densely),
the joints' limits (dense sampling, independent of the core's peak finder), the residual of
every mode of every joint on the flexible model (core/metrics, itself checked against lsim),
and a brute-force distance to the segment (a fine sampling of the segment).
"""
from dataclasses import replace
import math

from hypothesis import given, strategies as st
from hypothesis_settings import example_settings
import numpy as np
import pytest

from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner, UNBOUNDED_JERK_PROFILES
from vibration_shaping_ros.core.metrics import residual_amplitude
from vibration_shaping_ros.core.shaped_motion import LIMIT_TOLERANCE, synchronized
from vibration_shaping_ros.core.synchronization import (check_phase, path_deviation,
                                                        phase_modes, phase_planned,
                                                        phase_replanned)

LIMITS = (JointLimits(1.5, 8.0, 150.0, -3.0, 3.0), JointLimits(1.0, 4.0, 40.0),
          JointLimits(3.0, 12.0, 200.0), JointLimits(2.0, 10.0, 400.0))
MODES = ((Mode(5.0, 0.05), Mode(17.0, 0.02)), (Mode(2.5, 0.02),),
         (Mode(12.0, 0.05),), (Mode(31.0, 0.08),))
STARTS = (0.0, 0.2, -0.3, 0.1)
GOALS = (1.0, -0.4, 0.9, -1.2)
# (the four joints hold five modes: zv's 2 impulses per mode make 32, MAX_PHASE_IMPULSES)
METHODS = ('damped_jerk+zv', 'ruckig+zv', 'jerk_limited+none', 'quintic+zv', 'trapezoid+zv',
           'cubic+zv')


def planners(method):
    profile, shaper = method.split('+')
    return [MotionPlanner(profile, limits, modes, shaper) for limits, modes in zip(LIMITS, MODES)]


def dense(motions, count=4001):
    first = min(m.start_time for m in motions)
    last = max(m.end_time for m in motions)
    times = np.linspace(first - 0.01, last + 0.01, count)
    return times, np.array([m.evaluate(times) for m in motions])  # (joints, 4, n)


def check_on_line(motions, starts, goals, limits):
    """On the line from starts to goals (relative 1e-12), at the goals, within the limits."""
    times, values = dense(motions)
    deltas = np.subtract(goals, starts)
    lead = int(np.argmax(np.abs(deltas)))
    s = (values[lead, 0] - starts[lead]) / deltas[lead]  # the lead's progress, 0 .. 1
    assert np.min(s) >= -1e-12 and np.max(s) <= 1 + 1e-12
    for j, motion in enumerate(motions):
        line = starts[j] + s * deltas[j]
        assert np.max(np.abs(values[j, 0] - line)) <= 1e-12 * max(abs(deltas[j]), 1.0), j
        assert motion.evaluate([motion.end_time, motion.end_time + 1.0])[0].tolist() == \
            [goals[j]] * 2
        peaks = np.max(np.abs(values[j, 1:]), axis=1)
        bound = np.array([limits[j].max_velocity, limits[j].max_acceleration,
                          motion.limits.max_jerk]) * (1 + LIMIT_TOLERANCE)
        assert np.all(peaks <= bound), (j, peaks / bound)
    return times, values


@pytest.mark.parametrize('method', METHODS)
def test_phase_motion_is_the_straight_line_within_every_limit(method):
    motions = phase_planned(planners(method), STARTS, GOALS, 2.0)
    check_on_line(motions, STARTS, GOALS, LIMITS)
    assert path_deviation(motions, STARTS, GOALS) <= 1e-12
    # one end for all, one filter chain for all, holding every mode of every joint
    assert len({m.end_time for m in motions}) == 1
    assert len({(m.smoothing, m.shaper) for m in motions}) == 1
    if method.split('+')[0] in UNBOUNDED_JERK_PROFILES:
        assert all(math.isinf(m.limits.max_jerk) for m in motions)


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zv', 'quintic+zv'])
def test_each_joint_cancels_the_modes_of_every_joint(method):
    """Every joint's motion leaves every mode of the goal's joints at rest (to rounding)."""
    motions = phase_planned(planners(method), STARTS, GOALS, 0.0)
    alone = [planner.plan(start, goal) for planner, start, goal
             in zip(planners('ruckig+none'), STARTS, GOALS)]
    modes = phase_modes(planners(method))
    assert [m.frequency_hz for m in modes] == [2.5, 5.0, 12.0, 17.0, 31.0]
    for mode in modes:
        axis = FlexibleAxis.from_modes([mode])
        for motion, unshaped in zip(motions, alone):
            # (to ~1e-13 here; the unshaped move may nearly cancel a mode by itself)
            reference = max(residual_amplitude(axis, unshaped), 1e-3)
            assert residual_amplitude(axis, motion) <= 1e-9 * reference


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zv'])
def test_the_images_sample_like_their_own_evaluation(method):
    """Each image's sampler (the lead's Taylor data, mapped) = its exact evaluation."""
    motions = phase_planned(planners(method), STARTS, GOALS, 0.5)
    replanned, _ = phase_replanned(motions, 0.9, [s + 0.6 * (g - s)
                                                  for s, g in zip(STARTS, GOALS)])
    for motion in motions + replanned:
        times = np.linspace(0.4, motion.end_time + 0.1, 1501)
        expected = motion.evaluate(times)
        sampled = np.array([motion.sampler.state(t) for t in times]).T
        peaks = np.max(np.abs(expected), axis=1, keepdims=True)
        np.testing.assert_allclose(sampled / peaks, expected / peaks, rtol=0, atol=1e-12)
        table = motion.sampler.table()
        np.testing.assert_array_equal([table.state(t) for t in times[::50]], sampled.T[::50])


def test_none_and_time_leave_the_line_and_phase_does_not():
    none = [p.plan(s, g) for p, s, g in zip(planners('ruckig+zv'), STARTS, GOALS)]
    time_ = synchronized(none)
    phase = phase_planned(planners('ruckig+zv'), STARTS, GOALS, 0.0)
    deviations = [path_deviation(m, STARTS, GOALS) for m in (none, time_, phase)]
    assert deviations[0] > deviations[1] > 1e-3 > 1e-12 > deviations[2]


def brute_deviation(motions, starts, goals):
    """
    Largest distance of q(t) to the segment, the segment sampled at 20001 points.

    (Sampling the segment h apart overestimates a distance d by at most h^2 / 8d: 2e-8 here.)
    """
    times, values = dense(motions, 4001)
    q = values[:, 0].T  # (n, joints)
    s = np.linspace(0.0, 1.0, 20001)
    segment = np.asarray(starts) + s[:, None] * np.subtract(goals, starts)
    worst = 0.0
    for chunk in np.array_split(q, 40):
        distances = np.linalg.norm(chunk[:, None, :] - segment[None, :, :], axis=2)
        worst = max(worst, float(np.max(np.min(distances, axis=1))))
    return worst


def test_path_deviation_against_brute_force():
    none = [p.plan(s, g) for p, s, g in zip(planners('damped_jerk+zv'), STARTS, GOALS)]
    ours = path_deviation(none, STARTS, GOALS)
    theirs = brute_deviation(none, STARTS, GOALS)
    # the segment's sampling (1e-5 of its 2.2 length) and the time grids differ
    assert ours == pytest.approx(theirs, abs=2e-4)
    assert ours > 0.1


def test_non_moving_joints_rest_and_a_goal_at_the_start_holds():
    goals = (1.0, 0.2, 0.9, 0.1)  # joints 1 and 3 stay
    motions = phase_planned(planners('ruckig+zvd'), STARTS, goals, 0.0)
    for j in (1, 3):
        values = motions[j].evaluate(np.linspace(0.0, 3.0, 301))
        # (as the joint's own planner rests: planned to where it is, to rounding)
        np.testing.assert_allclose(values[0], STARTS[j], rtol=0, atol=1e-15)
        np.testing.assert_allclose(values[1:], 0.0, rtol=0, atol=1e-15)
    # only the moving joints' modes are shaped
    shaped = phase_planned(planners('ruckig+zvd'), STARTS, goals, 0.0)[0].shaper
    expected = planners('ruckig+zvd')[0]
    both = MotionPlanner('ruckig', LIMITS[0], MODES[0] + MODES[2], 'zvd')
    assert shaped.duration == pytest.approx(both.plan(0.0, 1.0).shaper.duration)
    assert shaped.duration > expected.plan(0.0, 1.0).shaper.duration
    still = phase_planned(planners('ruckig+zvd'), STARTS, STARTS, 0.0)
    for motion, start in zip(still, STARTS):
        values = motion.evaluate(np.linspace(0.0, 3.0, 301))
        np.testing.assert_allclose(values[0], start, rtol=0, atol=1e-15)


def test_phase_needs_one_method_and_goals_within_bounds():
    mixed = planners('ruckig+zvd')
    mixed[2] = MotionPlanner('ruckig', LIMITS[2], MODES[2], 'zv')
    with pytest.raises(ValueError, match='one method'):
        phase_planned(mixed, STARTS, GOALS, 0.0)
    with pytest.raises(ValueError):
        phase_planned(planners('ruckig+zv'), STARTS, (3.5, 0.0, 0.0, 0.0), 0.0)


def test_phase_refuses_shapers_of_too_many_impulses():
    """ZVD on five modes is 243 impulses: refused, with the way out; on two modes, planned."""
    with pytest.raises(ValueError, match='243 impulses'):
        check_phase(planners('ruckig+zvd'))
    with pytest.raises(ValueError, match='243 impulses'):
        phase_planned(planners('ruckig+zvd'), STARTS, GOALS, 0.0)
    check_phase(planners('ruckig+zv'))
    two = phase_planned(planners('ruckig+zvd'), STARTS, (STARTS[0], -0.4, 0.9, STARTS[3]), 0.0)
    assert len(two[1].shaper.times) == 9  # zvd for 2.5 and 12 Hz


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zv', 'trapezoid+zv'])
@pytest.mark.parametrize('fraction', [0.3, 0.7, 1.4, -0.5])
def test_replan_on_the_line_stays_on_it_and_is_continuous(method, fraction):
    """A new goal on the line (before, beyond or behind the start): one phase motion again."""
    motions = phase_planned(planners(method), STARTS, GOALS, 0.0)
    at = 0.35 * motions[0].end_time
    goals = [s + fraction * (g - s) for s, g in zip(STARTS, GOALS)]
    goals[0] = min(goals[0], 2.9)  # (within joint 0's bounds; the others have none)
    goals = [s + (goals[0] - STARTS[0]) / (GOALS[0] - STARTS[0]) * (g - s)
             for s, g in zip(STARTS, GOALS)]
    replanned, why = phase_replanned(motions, at, goals)
    assert replanned is not None, why
    # continuous where it takes over, then on the same line to the new goals
    valid = replanned[0].valid_from
    assert valid >= at
    orders = 2 if method.startswith('trapezoid') else 3  # (its acceleration may jump)
    for old, new in zip(motions, replanned):
        before, after = old.evaluate([valid]), new.evaluate([valid])
        np.testing.assert_allclose(after[:orders], before[:orders], rtol=0, atol=1e-9)
        assert new.valid_from == valid
    tail = [replace(m, valid_from=-math.inf) for m in replanned]
    line_start = [s + min(0.0, (goals[0] - STARTS[0]) / (GOALS[0] - STARTS[0])) * (g - s)
                  for s, g in zip(STARTS, GOALS)]
    line_end = [max(a, b) if g > s else min(a, b) for a, b, s, g
                in zip(GOALS, goals, STARTS, GOALS)]
    assert path_deviation(tail, line_start, line_end) <= 1e-11
    for new, goal, limits in zip(replanned, goals, LIMITS):
        assert new.evaluate([new.end_time + 0.5])[0, 0] == goal
        assert not new.limit_violations(valid)
        times = np.linspace(valid, new.end_time, 4001)
        peaks = np.max(np.abs(new.evaluate(times)[1:3]), axis=1)
        assert np.all(peaks <= np.array([limits.max_velocity, limits.max_acceleration])
                      * (1 + LIMIT_TOLERANCE))


def test_replans_that_cannot_stay_phase_say_why():
    motions = phase_planned(planners('ruckig+zv'), STARTS, GOALS, 0.0)
    at = 0.4 * motions[0].end_time
    result, why = phase_replanned(motions, at, (0.5, 0.5, 0.5, 0.5))
    assert result is None and 'off the line' in why
    separate = [p.plan(s, g) for p, s, g in zip(planners('ruckig+zv'), STARTS, GOALS)]
    result, why = phase_replanned(separate, at, GOALS)
    assert result is None and 'one phase motion' in why
    result, why = phase_replanned(motions, motions[0].end_time + 1.0, GOALS)
    assert result is None and 'no joint is moving' in why


@example_settings(30)
@given(method=st.sampled_from(METHODS),
       starts=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
       goals=st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
       still=st.sets(st.integers(0, 3), max_size=2))
def test_phase_property(method, starts, goals, still):
    goals = [start if j in still else goal for j, (start, goal) in enumerate(zip(starts, goals))]
    if max(abs(g - s) for s, g in zip(starts, goals)) < 1e-3:
        return
    motions = phase_planned(planners(method), starts, goals, 0.0)
    check_on_line(motions, starts, goals, LIMITS)
