"""
Tests of core/controller_points.py: what a joint_trajectory_controller makes of the points.

The controller is test/jtc.py, our own port of ros2_controllers' interpolation
(joint_trajectory_controller/src/trajectory.cpp) and message validation
(joint_trajectory_controller/src/joint_trajectory_controller.cpp), in the source's own form and
double arithmetic. The motion it is compared with is ShapedMotion.evaluate (not the sampler the
points are computed with). Over hypothesis-drawn goals of the example arm (config/small_arm.yaml),
methods (every profile, auto included, every shaper), synchronised or not, replans and message
start instants:

- the message passes the controller's validation;
- the controller's interpolation equals the motion within 1e-7 of each joint's range of motion;
- its velocity, acceleration and jerk (exact peaks of every segment) hold the limits within
  LIMIT_TOLERANCE plus jtc.rounding_floor, what double rounding does on the segment (negligible
  from a few milliseconds on; shorter segments come from events of different joints closer
  than that);
- in exact arithmetic, it differs from the motion by at most the points' error_bound (plus
  the rounding floor): the bound is honest;
- and the points are fewer than the uniform grid's at 500 Hz.
The uniform grid of the previous planned_trajectory fails the limit check (the test can fail).
"""
from __future__ import annotations

import math

from hypothesis import given, reject, strategies as st
from hypothesis_settings import example_settings as _settings
import jtc
from node_harness import load_config, NAMES
import numpy as np
import pytest

from vibration_shaping_ros.core.auto import AutoPlanner
from vibration_shaping_ros.core.controller_points import (controller_points, ControllerPoints,
                                                          MERGE, MIN_RANGE, RESOLUTION,
                                                          schedule_derivatives, schedule_events)
from vibration_shaping_ros.core.hermite import (CUBIC, interpolant, interpolate,
                                                interpolate_segments, PEANO,
                                                polynomial_derivatives, QUINTIC)
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner, PROFILES
from vibration_shaping_ros.core.shaped_motion import evaluate_schedule, LIMIT_TOLERANCE
from vibration_shaping_ros.core.shapers import SHAPER_NAMES
from vibration_shaping_ros.core.synchronization import planned_together, SYNCHRONIZATIONS

POSITION_TARGET = 1e-7  # of each joint's range of motion
PHASE_SHAPERS = ('none', 'zv')  # the arm's five modes: few enough impulses for phase
STAMP_NS = 1_000_000_000  # header.stamp of the messages built here (nonzero: absolute)


def arm():
    """(limits, modes) of each joint of the example arm, in NAMES order."""
    joints = load_config()['/**']['ros__parameters']['joints']
    result = []
    for name in NAMES:
        joint = joints[name]
        limits = JointLimits(joint['max_velocity'], joint['max_acceleration'],
                             joint['max_jerk'], joint['min_position'], joint['max_position'])
        modes = tuple(Mode(f, z) for f, z in zip(joint['frequencies_hz'],
                                                 joint['damping_ratios']))
        result.append((limits, modes))
    return result


ARM = arm()


def message_points(points: ControllerPoints):
    """Return the points as the controller receives them (time_from_start in ns)."""
    accelerations = points.accelerations
    return [jtc.Point(int(offset), points.positions[k].tolist(),
                      points.velocities[k].tolist(),
                      [] if accelerations is None else accelerations[k].tolist())
            for k, offset in enumerate(points.offsets_ns)]


def check_points(schedules, start, points: ControllerPoints, exact_bound=True, strict=True):
    """
    Check everything the module promises about `points` of `schedules` from `start`.

    Return, per joint, the largest position error / range and the largest excess of |v|,
    |a|, |j| over their limits, relative (rounding included); `strict=False` only measures.
    """
    received = message_points(points)
    assert jtc.validate(NAMES, received, NAMES, STAMP_NS, STAMP_NS) is None
    assert received[0].time_ns == 0
    end = max(schedule[-1].end_time for schedule in schedules)
    assert start + received[-1].time_ns * 1e-9 >= end - 1e-12
    for j, schedule in enumerate(schedules):
        assert points.positions[-1, j] == schedule[-1].goal
        # from its end on (its end's point included), exactly at rest at its goal
        rest = points.times >= schedule[-1].end_time - RESOLUTION
        assert np.all(points.positions[rest, j] == schedule[-1].goal), NAMES[j]
        assert np.all(points.velocities[rest, j] == 0.0), NAMES[j]
        if points.accelerations is not None:
            assert np.all(points.accelerations[rest, j] == 0.0), NAMES[j]
    assert np.all(points.velocities[-1] == 0.0)
    # each joint over its own motion (ranges of MIN_RANGE at least: a move of 1e-15 rad is
    # exact to a few ulp, not to 1e-7 of itself)
    sampled = [evaluate_schedule(schedule,
                                 np.linspace(start, max(start, schedule[-1].end_time), 4001))
               for schedule in schedules]
    ranges = np.array([max(np.ptp(values[0]), MIN_RANGE) for values in sampled])
    # the core's own evaluation is exact to ~1e-12 of each derivative's peak (test_sampler)
    evaluation = np.array([1e-11 * np.concatenate([[ranges[j]],
                                                   np.max(np.abs(values[1:]), axis=1)])
                           for j, values in enumerate(sampled)]).T  # (4, joints)
    # what rounding is relative to: the positions the joint's pieces reach, sent or not (a
    # state is evaluated on its piece, from Taylor data in the piece's own magnitude)
    scales = np.array([max([np.max(np.abs(points.positions[:, j]))]
                           + [max(abs(m.start_position), abs(m.goal)) for m in schedule])
                       for j, schedule in enumerate(schedules)])
    limits = np.array([[m.limits.max_velocity, m.limits.max_acceleration, m.limits.max_jerk]
                       for m in (schedule[-1] for schedule in schedules)]).T
    # what the stated bound is relative to: the joints' limits and (at least) MIN_RANGE
    np.testing.assert_array_equal(points.scale[1:], limits)
    assert np.all(points.scale[0] >= MIN_RANGE)
    relative = points.relative_error_bound()
    assert relative[0] <= 1e-7 or not strict, relative
    np.testing.assert_array_equal(relative[1:3], np.max(points.error_bound[1:3] / limits[:2],
                                                        axis=1))
    controller = jtc.Trajectory(STAMP_NS, received, STAMP_NS, received[0])
    starts, widths, degree, c = controller.polynomials()  # c (6, segments, joints)
    assert degree == points.degree
    floors = np.array([[jtc.rounding_floor(width, scale) for scale in scales]
                       for width in widths]).transpose(2, 0, 1)  # (3, segments, joints)
    peaks = jtc.segment_peaks(c, widths[:, None])
    allowed = (limits[:, None, :] * (1.0 + LIMIT_TOLERANCE) + floors
               + time_floor(schedules, start, points, limits, widths))
    if degree == CUBIC:
        allowed[2] = np.inf
    excess = peaks - allowed
    assert np.all(excess <= 0.0) or not strict, np.unravel_index(np.argmax(excess),
                                                                 excess.shape)
    worst = np.zeros((2, len(schedules)))  # position error / range; limit excess / limit
    worst[1] = np.max(peaks / limits[:, None, :], axis=(0, 1)) - 1.0
    # inside each segment: one-sided (the motion's jerk jumps at its ends)
    fractions = np.array([0.0, 1e-3, 0.25, 0.5, 0.75, 1.0 - 1e-3, 1.0])
    local = widths[:, None] * fractions[None, :]  # (segments, samples)
    ours = jtc.derivatives(c[:, :, :, None], local[:, None, :])[0].astype(float)
    times = start + (starts - STAMP_NS)[:, None] * 1e-9 + local
    exact = None
    if exact_bound:
        _, _, _, c_exact = jtc.Trajectory(STAMP_NS, received, STAMP_NS, received[0],
                                          np.longdouble).polynomials()
        exact = jtc.derivatives(c_exact[:, :, :, None],
                                local[:, None, 1:-1].astype(np.longdouble)).astype(float)
    for j, schedule in enumerate(schedules):
        motion = evaluate_schedule(schedule, times.ravel()).reshape((4,) + times.shape)
        error = np.abs(ours[:, j] - motion[0]) / ranges[j]
        assert np.all(error <= POSITION_TARGET) or not strict, (NAMES[j], np.max(error))
        worst[0, j] = float(np.max(error))
        if exact is None:
            continue
        deviation = np.abs(exact[:, :, j] - motion[:, :, 1:-1])  # (4, segments, samples)
        bound = points.error_bound[:, j, None, None] + evaluation[:, j, None, None]
        bound = bound + np.concatenate([np.full((1, len(widths)), 64 * np.spacing(scales[j])),
                                        floors[:, :, j]])[:, :, None]
        assert np.all(deviation <= bound * (1 + 1e-9)), (NAMES[j], np.max(deviation / bound,
                                                                          axis=(1, 2)))
    return worst


_AUTO_PLANNERS = []


def auto_planners():
    """Return the `auto` planner of each joint of the arm (built once: it designs shapers)."""
    if not _AUTO_PLANNERS:
        _AUTO_PLANNERS.extend(AutoPlanner(limits, modes) for limits, modes in ARM)
    return _AUTO_PLANNERS


# Peak over s in [0, 1] of the k-th derivative (k = 0..3) of the Hermite basis function of
# the highest derivative a point holds, at one end (the other data zero), times h^(k - m):
# quintic, acceleration: s^2 (1 - s)^3 / 2; cubic, velocity: s (1 - s)^2.
_END_BASIS = {QUINTIC: (2, np.array([0.01728, 0.0677878, 1.0, 9.0])),
              CUBIC: (1, np.array([4.0 / 27.0, 1.0, 4.0, 6.0]))}


def time_floor(schedules, start, points: ControllerPoints, limits, widths) -> np.ndarray:
    """
    Bound (3, segments, joints) on what the time grid moves |v|, |a|, |j| by.

    A message's times are whole nanoseconds: an event delta from its point (half a
    nanosecond, or up to MERGE where events of several joints share a point) leaves a
    mismatch of the derivative that jumps there (at most twice its limit) x delta between the
    pieces at the point, taken back to zero over the joint's interval between its events
    (width W) by the Hermite basis: |d| W^(m - k) x its peaks.
    """
    order, peaks = _END_BASIS[points.degree]
    jump = 2.0 * limits[order]  # (joints,): of the acceleration (cubic) or the jerk
    floor = np.zeros((3, len(widths), len(schedules)))
    middles = points.times[:-1] + 0.5 * widths
    for j, schedule in enumerate(schedules):
        events = np.concatenate([[start], schedule_events(schedule, start),
                                 [points.times[-1]]])
        nearest = points.times[np.clip(np.searchsorted(points.times, events), 0,
                                       len(points.times) - 1)]
        before = points.times[np.clip(np.searchsorted(points.times, events) - 1, 0, None)]
        delta = np.minimum(np.abs(nearest - events), np.abs(before - events))
        delta[delta > MERGE] = 0.0  # not an event's point: no allowance
        interval = np.clip(np.searchsorted(events, middles) - 1, 0, len(events) - 2)
        width = np.maximum(np.diff(events)[interval], widths)
        if not np.isfinite(jump[j]):
            continue
        mismatch = jump[j] * np.maximum(delta[interval], delta[interval + 1])
        for k in (1, 2, 3):
            floor[k - 1, :, j] = peaks[k] * mismatch * width ** (order - k)
    return floor


@st.composite
def arm_motions(draw, profiles=PROFILES + ('auto',), shapers=SHAPER_NAMES):
    """
    Schedules of the arm's joints and a message start, as the node makes them.

    Every joint planned from rest at 0, synchronised as the node's `synchronization` does
    (none; time: stretched to end together; phase: one line, one chain), some replanned once
    or twice from a common instant (each on its own: a phase motion replanned off its line).
    """
    profile = draw(st.sampled_from(profiles))
    shaper = 'auto' if profile == 'auto' else draw(st.sampled_from(shapers))
    synchronization = draw(st.sampled_from(('none', 'time')
                                           if profile == 'auto' or shaper not in PHASE_SHAPERS
                                           else SYNCHRONIZATIONS))
    if profile == 'auto':
        planners = auto_planners()
    else:
        planners = [MotionPlanner(profile, limits, modes, shaper) for limits, modes in ARM]
    # (the core plans moves shorter than 1e-12 as none: no goals that close to the start)
    positions = [st.one_of(st.just(0.0), st.floats(limits.min_position, limits.max_position)
                           .filter(lambda g: abs(g) > 1e-6)) for limits, _ in ARM]
    targets = [draw(goals) for goals in positions]
    motions = planned_together(planners, [0.0] * len(planners), targets, 0.0, synchronization)
    schedules = []
    replan = draw(st.floats(0.0, 1.5))
    starts = [0.0]
    for motion, goals in zip(motions, positions):
        schedule = [motion]
        instant = replan
        for _ in range(draw(st.integers(0, 2))):
            # time goes forward, a joint's goals a period apart at least (the node plans at
            # its ticks, 1 kHz at most); closer takeovers are merged into one point (MERGE)
            instant += draw(st.floats(1e-3, 0.05))
            if instant >= schedule[-1].end_time:
                break
            replanned = schedule[-1].replanned(instant, draw(goals))
            if replanned is None:  # (the node then keeps the motion: nothing to test)
                break
            if replanned.end_time - instant > 60.0:
                # known core bugs, not of the points: a cubic's replan, or the replan of a
                # synchronised motion that stood still (stretched: its limits ~0), can take
                # hundreds of seconds
                reject()
            schedule.append(replanned)
            starts.append(replanned.valid_from)
        schedules.append(schedule)
    start = draw(st.sampled_from(starts)) - draw(st.sampled_from([0.0, 0.0123456789]))
    method = f'{profile}+{shaper} {synchronization}'
    return method, schedules, max(0.0, start)


@_settings(40)
@given(arm_motions())
def test_the_controller_executes_the_motion(case):
    method, schedules, start = case
    points = controller_points(schedules, start)
    check_points(schedules, start, points)
    end = max(schedule[-1].end_time for schedule in schedules)
    assert len(points.offsets_ns) <= max(2, math.ceil((end - start) * 500.0) + 1)


def uniform_points(schedules, start, rate_hz=500.0) -> ControllerPoints:
    """Sample the motion every 1 / rate_hz from start: the previous ~/planned_trajectory."""
    end = max(schedule[-1].end_time for schedule in schedules)
    count = max(1, math.ceil((end - start) * rate_hz - 1e-9))
    offsets = np.rint(np.arange(count + 1) / rate_hz * 1e9).astype(np.int64)
    times = start + offsets * 1e-9
    states = np.array([evaluate_schedule(schedule, times, 3) for schedule in schedules])
    return ControllerPoints(offsets, times, states[:, 0].T, states[:, 1].T, states[:, 2].T,
                            QUINTIC, np.zeros((4, len(schedules))),
                            np.array([[max(np.ptp(states[j, 0]), MIN_RANGE),
                                       schedule[-1].limits.max_velocity,
                                       schedule[-1].limits.max_acceleration,
                                       schedule[-1].limits.max_jerk]
                                      for j, schedule in enumerate(schedules)]).T)


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zvd', 'jerk_limited+none'])
def test_the_uniform_grid_breaks_the_jerk_limit_and_the_points_do_not(method):
    profile, shaper = method.split('+')
    schedules = [[MotionPlanner(profile, limits, modes, shaper).plan(0.0, goal, 0.0)]
                 for (limits, modes), goal in zip(ARM, [0.9, -0.4, -0.5, 0.6])]
    with pytest.raises(AssertionError):
        check_points(schedules, 0.0, uniform_points(schedules, 0.0), exact_bound=False)
    uniform = check_points(schedules, 0.0, uniform_points(schedules, 0.0), exact_bound=False,
                           strict=False)
    points = controller_points(schedules, 0.0)
    worst = check_points(schedules, 0.0, points)
    assert np.max(uniform[1]) > 0.01 and np.max(worst[1]) < 1e-4  # (rounding floor included)
    assert len(points.offsets_ns) < len(uniform_points(schedules, 0.0).offsets_ns) / 2


def test_points_of_a_motion_at_rest_and_of_cubic_profiles():
    limits, modes = ARM[2]
    hold = MotionPlanner('ruckig', limits, modes).hold(0.3, 0.0)
    points = controller_points([[hold]], 5.0)
    assert points.offsets_ns.tolist() == [0]
    assert points.positions[:, 0].tolist() == [0.3]
    for profile in ('cubic', 'trapezoid'):
        schedules = [[MotionPlanner(profile, limits, modes, shaper).plan(0.0, goal, 0.0)]
                     for (limits, modes), goal, shaper in zip(ARM, [0.9, -0.4, -0.5, 0.6],
                                                              ['zv', 'none', 'zvd', 'none'])]
        points = controller_points(schedules, 0.0)
        assert points.degree == CUBIC and points.accelerations is None  # a jumps: cubic
        check_points(schedules, 0.0, points)


# ---- the interpolation and its error bound (hermite.py) ---------------------------------------

def test_interpolant_is_the_controllers_polynomial():
    """Core's normalised Hermite form = the controller's own formula (two implementations)."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        p0, p1, v0, v1, a0, a1 = rng.normal(size=6)
        h = 10.0 ** rng.uniform(-3, 0.5)
        for degree, accelerations in ((QUINTIC, True), (CUBIC, False)):
            a = jtc.Point(0, [p0], [v0], [a0] if accelerations else [])
            b = jtc.Point(0, [p1], [v1], [a1] if accelerations else [])
            found, theirs = jtc.coefficients(a, b, h, np.longdouble)
            assert found == degree
            ours = interpolant(degree, p1 - p0, v0, a0, v1, a1, h)
            ours[0] += p0
            np.testing.assert_allclose(ours, theirs[:, 0].astype(float), rtol=1e-9, atol=1e-9)


def _random_points(rng, offsets, joints, fields):
    """Random values of `fields` fields at `offsets` (ns), and the port's Trajectory of them."""
    values = [rng.normal(size=(len(offsets), joints)) for _ in range(fields)]
    points = [jtc.Point(int(offset), *(v[k].tolist() for v in values))
              for k, offset in enumerate(offsets)]
    stamp = 5_000_000_000
    return values, stamp, jtc.Trajectory(stamp, points, stamp, points[0], np.longdouble)


@pytest.mark.parametrize('fields', [3, 2, 1])
def test_interpolate_samples_like_the_controller(fields):
    """hermite.interpolate at any instants = the port's sample (position, velocity, accel.)."""
    rng = np.random.default_rng(fields)
    count = 9
    offsets = np.cumsum(rng.integers(1_000_000, 300_000_000, count))
    offsets -= offsets[0]
    values, stamp, controller = _random_points(rng, offsets, 2, fields)
    instants = np.sort(rng.integers(0, offsets[-1] + 10 ** 8, 400))
    instants[:count] = offsets  # on the points themselves too
    ours = interpolate(offsets * 1e-9, *values, *([None] * (3 - fields)), instants * 1e-9)
    theirs = np.array([controller.sample(stamp + int(k)) for k in instants], dtype=float)
    theirs = theirs.transpose(1, 0, 2)  # (3, n, joints)
    scale = np.max(np.abs(theirs), axis=1, keepdims=True)
    scale[scale == 0.0] = 1.0  # (a line's accelerations: zero in both)
    np.testing.assert_allclose(ours / scale, theirs / scale, rtol=0, atol=1e-9)


@pytest.mark.parametrize('fields', [3, 2, 1])
def test_interpolate_segments_is_the_controllers_interpolation_too(fields):
    """hermite.interpolate_segments (every segment at once, in s) = the port's samples."""
    rng = np.random.default_rng(10 + fields)
    count, joints = 9, 3
    offsets = 16 * np.cumsum(rng.integers(100_000, 20_000_000, count))  # (sixteenths: ns)
    offsets -= offsets[0]
    values, stamp, controller = _random_points(rng, offsets, joints, fields)
    fractions = np.array([0.0, 0.125, 0.5, 0.75, 0.9375])
    ours = interpolate_segments(offsets * 1e-9, *values, *([None] * (3 - fields)), fractions)
    assert ours.shape == (count - 1, len(fractions), joints)
    instants = offsets[:-1, None] + np.diff(offsets)[:, None] * fractions  # (whole ns)
    theirs = np.array([[controller.sample(stamp + int(k))[0] for k in row]
                       for row in instants], dtype=float)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * np.max(np.abs(theirs)))
    np.testing.assert_array_equal(ours[:, 0], values[0][:-1])  # at the points: exactly


def test_polynomial_derivatives_are_numpys():
    """hermite.polynomial_derivatives (Horner) = numpy's polynomial derivatives."""
    rng = np.random.default_rng(3)
    coefficients = rng.normal(size=(40, 6))
    u = rng.uniform(-2.0, 2.0, 40)
    ours = polynomial_derivatives(coefficients, u, 6)
    for order in range(6):
        theirs = [np.polynomial.polynomial.polyval(x, np.polynomial.polynomial.polyder(c, order))
                  for c, x in zip(coefficients, u)]
        np.testing.assert_allclose(ours[order], theirs, rtol=1e-12, atol=1e-12)


def test_a_schedule_is_its_motions_each_from_its_takeover_on():
    """schedule_derivatives: the motion in effect; a takeover instant from both sides."""
    planner = MotionPlanner.from_method('damped_jerk+zv', JointLimits(1.5, 8.0, 150.0),
                                        (Mode(5.0, 0.05),))
    first = planner.plan(0.0, 1.0, 0.0)
    second = first.replanned(0.3 * first.end_time, -0.5)
    third = second.replanned(second.valid_from + 0.2, 0.4)
    schedule = [first, second, third]
    takeovers = [second.valid_from, third.valid_from]
    times = np.concatenate([np.linspace(-0.1, third.end_time + 0.1, 501), takeovers])
    np.testing.assert_allclose(schedule_derivatives(schedule, times, 4),
                               evaluate_schedule(schedule, times), rtol=0, atol=1e-9)
    for before, after, instant in ((first, second, takeovers[0]),
                                   (second, third, takeovers[1])):
        np.testing.assert_array_equal(
            schedule_derivatives(schedule, [instant], 7, left=True),
            before.sampler.derivatives([instant], 7, left=True))
        np.testing.assert_array_equal(schedule_derivatives(schedule, [instant], 7),
                                      after.sampler.derivatives([instant], 7))
    # anchors choose the piece: a time evaluated on another motion's piece continues it
    at = np.array([takeovers[0] + 0.01])
    np.testing.assert_array_equal(
        schedule_derivatives(schedule, at, 4, anchors=[takeovers[0] - 1e-3]),
        first.sampler.derivatives(at, 4))


def _peano_kernel(degree, k, t, u):
    """d^k/dt^k K(t, u), K the Peano kernel of the degree-d Hermite interpolant on [0, 1]."""
    order = degree + 1
    plus = np.maximum(t[:, None] - u[None, :], 0.0)
    g = math.perm(order - 1, k) * plus ** (order - 1 - k)
    # the interpolant of (x - u)_+^(order - 1): data at x = 1 (all zero at x = 0)
    one = 1.0 - u
    if degree == QUINTIC:
        data = (one ** 5, 0 * u, 0 * u, 5 * one ** 4, 20 * one ** 3)
    else:
        data = (one ** 3, 0 * u, 0 * u, 3 * one ** 2, 0 * u)
    c = interpolant(degree, data[0], data[1], data[2], data[3], data[4], 1.0)  # (n_u, 6)
    powers = np.array([math.perm(i, k) * t ** max(i - k, 0) if i >= k else 0 * t
                       for i in range(6)])  # (6, n_t)
    return (g - powers.T @ c.T) / math.factorial(order - 1)


@pytest.mark.parametrize('degree, orders', [(QUINTIC, 4), (CUBIC, 3)])
def test_peano_constants_are_the_sharp_bounds(degree, orders):
    """max_t int |K_k(t, u)| du = PEANO[k] (brute force): the bound holds and is reached."""
    u = (np.arange(3000) + 0.5) / 3000
    t = np.linspace(0.0, 1.0, 801)
    for k in range(orders):
        integral = np.abs(_peano_kernel(degree, k, t, u)).mean(axis=1)
        assert np.max(integral) == pytest.approx(PEANO[degree][k], rel=2e-3)


def test_peano_bound_holds_for_an_exponential():
    """The quintic through e^{-s t} stays within PEANO[k] max|f^(6)| h^(6-k), nearly reached."""
    s, h = 7.0, 0.3
    f = [(-s) ** n for n in range(7)]  # derivatives at 0 (times e^{-s t})
    e = math.exp(-s * h)
    c = interpolant(QUINTIC, e - 1.0, f[1], f[2], f[1] * e, f[2] * e, h)
    c[0] = 1.0
    t = np.linspace(0.0, h, 2001)
    powers = [(-s) ** k * np.exp(-s * t) for k in range(4)]
    polynomial = np.polynomial.Polynomial(c)
    for k in range(4):
        error = np.max(np.abs(powers[k] - polynomial.deriv(k)(t)))
        bound = PEANO[QUINTIC][k] * s ** 6 * h ** (6 - k)
        assert error <= bound and error >= 0.2 * bound, (k, error, bound)


# ---- the controller port itself ---------------------------------------------------------------

def test_port_samples_like_the_controller():
    """Before the first point, on segments (linear/cubic/quintic), after the last point."""
    points = [jtc.Point(100, [1.0], [0.0], [0.0]), jtc.Point(300, [2.0], [0.0], [0.0]),
              jtc.Point(400, [2.5])]
    trajectory = jtc.Trajectory(1000, points, 1050, jtc.Point(0, [0.0]))
    assert trajectory.sample(1000) is None  # before the controller took the message
    # from its state at 1050 to the first point at 1100 (zeros for v, a): quintic
    halfway = trajectory.sample(1075)
    assert halfway[0, 0] == pytest.approx(0.5) and halfway[1, 0] == pytest.approx(1.875e9 / 50)
    assert trajectory.sample(1200)[0, 0] == pytest.approx(1.5)  # quintic, symmetric
    # the last segment: its end point has positions only -> linear
    values = trajectory.sample(1350)
    assert values[0, 0] == pytest.approx(2.25) and values[1, 0] == pytest.approx(0.5e9 / 100)
    assert trajectory.sample(10 ** 6)[:, 0].tolist() == [2.5, 0.0, 0.0]  # holds the last


def test_port_validates_like_the_controller():
    names = ['a', 'b']
    good = [jtc.Point(0, [0.0, 0.0]), jtc.Point(10, [1.0, 1.0], [0.0, 0.0])]
    assert jtc.validate(names, good, names) is None
    assert 'match' in jtc.validate(['a'], good, names)
    assert 'Empty trajectory' in jtc.validate(names, [], names)
    assert "doesn't match" in jtc.validate(['a', 'c'], good, names)
    moving = [jtc.Point(0, [0.0, 0.0]), jtc.Point(10, [1.0, 1.0], [0.0, 1e-6])]
    assert 'not zero' in jtc.validate(names, moving, names)
    late = [jtc.Point(10, [0.0, 0.0]), jtc.Point(10, [1.0, 1.0])]
    assert 'strictly increasing' in jtc.validate(names, late, names)
    short = [jtc.Point(0, [0.0])]
    assert 'Mismatch' in jtc.validate(names, short, names)
    assert 'past' in jtc.validate(names, good, names, stamp_ns=5, now_ns=100)
    assert jtc.validate(names, good, names, stamp_ns=5, now_ns=15) is None
