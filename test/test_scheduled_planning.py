"""Phase-wise shaping and the scheduled methods: exact ends, limits, cancellation."""
import math

import numpy as np
import pytest

from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import simulate_motion
from vibration_shaping_ros.core.phase_shaping import aligned, EdgeFilter, phases, \
    reference_edges, shaped_reference
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis
from vibration_shaping_ros.core.scheduled_planning import damped_jerk_steps, \
    parse_scheduled_method, ScheduledPlanner
from vibration_shaping_ros.core.shaped_motion import ReferencePlanner, ShapedMotion
from vibration_shaping_ros.core.shapers import zvd

LIMITS = JointLimits(1.0, 3.0, 30.0)
MODES = (Mode(3.0, 0.02),)
FALLING = FrequencySchedule([0.0, 1.0], [1.0, 0.6])


@pytest.mark.parametrize('jerk', [30.0, math.inf])
def test_edges_rebuild_the_reference_and_one_shaper_is_the_shaped_motion(jerk):
    planner = ReferencePlanner('ruckig', 1.0, 3.0, jerk)
    reference = planner.plan((0.2, 0.0, 0.0), 1.3, 0.5)
    edges = reference_edges(reference)
    assert len(edges) == 4 and phases(edges) == [0, 0, 1, 1]
    times = np.linspace(0.4, reference.end_time + 0.4, 3001)
    plain = shaped_reference(reference, edges, aligned(edges, [EdgeFilter()] * len(edges)))
    assert np.max(np.abs(plain.derivatives(times, 3) - reference.derivatives(times, 3))) \
        < 1e-12
    # the same shaper on every edge: ShapedMotion's convolution of the whole reference
    shaper = zvd(Mode(2.0, 0.05))
    output = shaped_reference(reference, edges, aligned(edges, [EdgeFilter(shaper)] * 4))
    motion = ShapedMotion(reference, planner, LIMITS, shaper=shaper, start_time=0.5)
    assert np.max(np.abs(output.derivatives(times, 3) - motion.evaluate(times, 3))) < 1e-12


def test_parse_scheduled_method():
    assert parse_scheduled_method('ruckig+zvd@edges') == ('ruckig', 'zvd', 'edges')
    assert parse_scheduled_method('jerk_limited') == ('jerk_limited', 'none', None)
    for bad in ('ruckig@nowhere', 'quintic+zv@edges', 'damped_jerk@edges', 'ruckig+xx@end'):
        with pytest.raises(ValueError):
            parse_scheduled_method(bad)


@pytest.mark.parametrize('method', ['ruckig+zv@edges', 'trapezoid+zvd@edges',
                                    'jerk_limited@phases', 'ruckig+ei@phases',
                                    'ruckig+2hump_ei@range', 'jerk_limited+zvd@end',
                                    'damped_jerk+zvd@phases'])
def test_scheduled_motions_end_at_the_goal_at_rest_within_the_limits(method):
    modes = MODES + (Mode(8.0, 0.05),)
    schedule = FrequencySchedule([0.0, 0.5, 1.0], [[1.0, 1.0], [0.8, 0.9], [0.6, 0.7]])
    for start, goal in ((0.0, 1.0), (0.9, 0.3)):
        motion = ScheduledPlanner(method, LIMITS, modes, schedule).plan(start, goal, 0.25)
        assert motion.start_time == 0.25
        # (a trapezoid's acceleration jumps at the start; a shaped motion's position there
        # is a sum of copies: rounding)
        assert motion.evaluate([0.25])[:2, 0] == pytest.approx([start, 0.0], abs=1e-12)
        assert motion.evaluate([motion.end_time + 1e-9])[:, 0].tolist() == [goal, 0, 0, 0]
        assert motion.limit_violations() == ()


def test_a_constant_schedule_plans_as_today():
    constant = FrequencySchedule.constant()
    for method in ('ruckig+zvd@start', 'ruckig+zvd@mid', 'jerk_limited@end', 'ruckig+zvd'):
        got = ScheduledPlanner(method, LIMITS, MODES, constant).plan(0.0, 1.0)
        today = MotionPlanner.from_method(method.partition('@')[0], LIMITS, MODES).plan(0.0, 1.0)
        assert got.duration == today.duration
    # phase-wise ZVD on a constant plant is the ZVD: no residual
    plant = ScheduledAxis(MODES, constant).along(1.0)
    motion = ScheduledPlanner('ruckig+zvd@edges', LIMITS, MODES, constant).plan(0.0, 1.0)
    assert np.sum(plant.residual_envelope(simulate_motion(plant, motion).end_state)) < 1e-9


def test_edge_wise_shaping_cancels_a_40_percent_fall():
    plant = ScheduledAxis(MODES, FALLING).along(1.0)

    def residual(method):
        motion = ScheduledPlanner(method, LIMITS, MODES, FALLING).plan(0.0, 1.0)
        return float(np.sum(plant.residual_envelope(simulate_motion(plant, motion).end_state)))

    fixed = min(residual('ruckig+zvd@start'), residual('ruckig+zvd@end'))
    assert fixed > 1e-3                    # ~3.5e-3 m: the end frequency's ZVD misses
    assert residual('ruckig+zv@edges') < 1e-2 * fixed


def test_another_joint_schedules_the_edges():
    elbow = MotionPlanner('ruckig', JointLimits(2.0, 6.0, 60.0)).plan(0.0, 1.0, 0.0)
    schedule = FrequencySchedule([0.0, 1.0], [1.0, 0.7], joint='elbow')
    planner = ScheduledPlanner('ruckig+zvd@edges', LIMITS, MODES, schedule,
                               scheduling=lambda t: elbow.evaluate(t)[:3])
    motion = planner.plan(0.0, 0.5)
    assert motion.limit_violations() == ()
    assert motion.evaluate([motion.end_time + 1e-9])[0, 0] == 0.5
    plant = ScheduledAxis(MODES, schedule).along(1.0, lambda t: elbow.evaluate(t)[:3])
    response = simulate_motion(plant, motion)
    assert np.sum(plant.residual_envelope(response.end_state)) < 1e-5


@pytest.mark.parametrize('damping', [0.0, 0.05, 0.2, 0.3])
def test_the_damped_jerk_staircase(damping):
    """Zero residual at the mode (THEORY's V), the exponential's acceleration sampled, m least."""
    mode = Mode(2.0, damping)
    change, max_jerk = 3.0, 12.0
    shaper, h = damped_jerk_steps(mode, change, max_jerk)
    times, amplitudes = shaper.times, shaper.amplitudes
    count = len(times)
    assert np.allclose(np.diff(times), h, rtol=1e-12) and count >= 8
    window = count * h
    m = window / mode.damped_period
    assert m == pytest.approx(round(m), abs=1e-9)
    # percentage residual vibration of the impulses at the mode (THEORY.md section 4)
    zw, wd = mode.damping * mode.omega, mode.damped_omega
    weights = amplitudes * np.exp(zw * times)
    residual = np.exp(-zw * times[-1]) * math.hypot(weights @ np.cos(wd * times),
                                                    weights @ np.sin(wd * times))
    assert residual < 1e-12
    # the ramp's acceleration at k h is the truncated exponential's S(k h) (THEORY.md)
    u = h * np.arange(count + 1)
    s = zw
    exact = (1.0 - np.exp(-s * u)) / (1.0 - np.exp(-s * window)) if s > 0.0 else u / window
    assert np.allclose(np.concatenate([[0.0], np.cumsum(amplitudes)]), exact, atol=1e-12)
    # the peak jerk (the first step) holds the limit; one period less would not
    assert change * amplitudes[0] / h <= max_jerk * (1 + 1e-12)
    if round(m) > 1:
        shorter = (round(m) - 1) * mode.damped_period / max(8, round(m))
        first = 1.0 / np.sum(np.exp(-s * shorter * np.arange(max(8, round(m)))))
        assert change * first / shorter > max_jerk


def test_the_dissociated_damped_jerk_cancels_each_phase_at_its_own_mode():
    """
    Frequency and damping differ between the start and the goal, constant within each phase.

    Each phase's staircase is tuned to its own pose: no residual (the cruise excites nothing),
    while the damped-jerk profile tuned to one end leaves the other phase's vibration.
    """
    limits = JointLimits(1.0, 3.0, 30.0)
    schedule = FrequencySchedule([0.0, 0.8, 2.2, 3.0], [1.0, 1.0, 0.7, 0.7],
                                 [0.05, 0.05, 0.15, 0.15])
    modes = (Mode(3.0, 0.05),)
    plant = ScheduledAxis(modes, schedule).along(3.0)

    def residual(method):
        motion = ScheduledPlanner(method, limits, modes, schedule).plan(0.0, 3.0)
        assert motion.limit_violations() == ()
        return float(np.sum(plant.residual_envelope(simulate_motion(plant, motion).end_state)))

    assert residual('ruckig') > 1e-2                       # ~1.9e-2 m
    assert residual('damped_jerk@start') > 1e-3            # ~6e-3: the goal's phase missed
    assert residual('damped_jerk@end') > 1e-6              # ~3e-6: the start's (by luck small)
    assert residual('damped_jerk@phases') < 1e-12          # ~2e-14
    assert residual('jerk_limited@phases') > 1e-3          # ~2e-3: its box ignores the damping


@pytest.mark.parametrize('start, goal', [(0.0, 1.0), (0.9, 0.3), (0.0, 0.05)])
def test_the_dissociated_damped_jerk_holds_the_limits_on_a_dense_grid(start, goal):
    """Brute force: v and a sampled, the jerk from differences of the sampled acceleration."""
    modes = (Mode(3.0, 0.1), Mode(8.0, 0.05))
    schedule = FrequencySchedule([0.0, 1.0], [[1.0, 1.0], [0.6, 0.7]])
    planner = ScheduledPlanner('damped_jerk+zv@phases', LIMITS, modes, schedule)
    motion = planner.plan(start, goal)
    times = np.linspace(motion.start_time, motion.end_time, 200001)
    p, v, a = motion.evaluate(times, 3)
    assert np.max(np.abs(v)) <= LIMITS.max_velocity * (1 + 1e-9)
    assert np.max(np.abs(a)) <= LIMITS.max_acceleration * (1 + 1e-9)
    assert np.max(np.abs(np.diff(a) / np.diff(times))) <= LIMITS.max_jerk * (1 + 1e-6)
    # the output itself reaches the goal at rest: the sample dt before its end is within the
    # jerk limit's reach of it
    dt, jerk = times[-1] - times[-2], LIMITS.max_jerk
    assert p[0] == pytest.approx(start, abs=1e-12)
    assert abs(a[-2]) <= jerk * dt * (1 + 1e-6)
    assert abs(v[-2]) <= jerk * dt ** 2 / 2 * (1 + 1e-6) + 1e-12
    assert abs(p[-2] - goal) <= jerk * dt ** 3 / 6 * (1 + 1e-6) + 1e-12
