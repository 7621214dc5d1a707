"""Shaping a given trajectory (core/trajectory_shaping.py) against independent references."""
from dataclasses import replace
import math

from hypothesis import given, strategies as st
from hypothesis_settings import example_settings
import jtc
import numpy as np
import pytest

from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.shaped_motion import LIMIT_TOLERANCE
from vibration_shaping_ros.core.trajectory_shaping import (
    FLOAT_EPSILON, JointModel, JointTrajectory, output_peaks, path_deviation, shape_trajectory,
    trajectory_references, TrajectoryPoint, TrajectoryRefused, validate_trajectory)

LIMITS = JointLimits(2.0, 8.0, 80.0, -3.0, 3.0)
JOINTS = (JointModel('a', LIMITS, (Mode(3.0, 0.03),)),
          JointModel('b', replace(LIMITS, max_jerk=60.0), (Mode(7.0, 0.05),)))


def _smooth(waypoints, duration, count):
    """Points through `waypoints` (rows) on a quintic time law: p, v, a, at rest at the ends."""
    from scipy.interpolate import CubicSpline
    waypoints = np.asarray(waypoints, dtype=float)
    curve = CubicSpline(np.linspace(0.0, 1.0, len(waypoints)), waypoints, bc_type='natural')
    t = np.linspace(0.0, duration, count)
    x = t / duration
    s = 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5
    ds = (30 * x ** 2 - 60 * x ** 3 + 30 * x ** 4) / duration
    dds = (60 * x - 180 * x ** 2 + 120 * x ** 3) / duration ** 2
    q, dq, ddq = curve(s), curve(s, 1), curve(s, 2)
    v = dq * ds[:, None]
    a = ddq * ds[:, None] ** 2 + dq * dds[:, None]
    v[[0, -1]] = a[[0, -1]] = 0.0
    return [TrajectoryPoint(ti, qi, vi, ai) for ti, qi, vi, ai in zip(t, q, v, a)]


def _example(duration=1.2, count=9, names=('a', 'b')):
    waypoints = [[0.0, 0.0], [0.5, -0.3], [0.8, 0.3], [0.3, 0.6]]
    return JointTrajectory(names, tuple(_smooth(waypoints, duration, count)))


@st.composite
def trajectories(draw, fields=None):
    """Trajectories of 1..3 joints, 2..6 points (ns times), every field combination."""
    joints = draw(st.integers(1, 3))
    count = draw(st.integers(2, 6))
    kind = fields or draw(st.sampled_from(['p', 'pv', 'pva', 'mixed']))
    value = st.floats(-2.0, 2.0)
    gaps = draw(st.lists(st.integers(50_000_000, 900_000_000), min_size=count - 1,
                         max_size=count - 1))
    times = np.concatenate([[draw(st.integers(0, 300_000_000))],
                            np.cumsum(gaps)]).astype(np.int64)
    times[1:] += times[0]
    points = []
    for index in range(count):
        end = index in (0, count - 1)
        here = kind if kind != 'mixed' else draw(st.sampled_from(['p', 'pv', 'pva']))
        positions = [draw(value) for _ in range(joints)]
        velocities = [0.0 if end else draw(value) for _ in range(joints)] \
            if 'v' in here else []
        accelerations = [0.0 if end else 4.0 * draw(value) for _ in range(joints)] \
            if 'a' in here else []
        points.append(jtc.Point(int(times[index]), positions, velocities, accelerations))
    return [f'j{k}' for k in range(joints)], points


def _ours(names, points):
    """Return the same trajectory as trajectory_shaping takes it (times in s)."""
    return JointTrajectory(tuple(names), tuple(
        TrajectoryPoint(p.time_ns * 1e-9, p.positions, p.velocities, p.accelerations)
        for p in points))


@example_settings(60)
@given(trajectories(), st.data())
def test_references_are_the_controllers_interpolation(trajectory, data):
    names, points = trajectory
    # the controller's state when it took the message: the first point, at time 0
    run = jtc.Trajectory(0, points, 0, jtc.Point(0, points[0].positions), dtype=np.longdouble)
    references = trajectory_references(_ours(names, points), names)
    first, last = points[0].time_ns, points[-1].time_ns
    instants = sorted(data.draw(st.lists(st.integers(first, last + 100_000_000),
                                         min_size=1, max_size=20)))
    scale = 1.0 + max(abs(x) for p in points for x in p.positions)
    for instant in instants:
        expected = np.asarray(run.sample(instant), dtype=float)  # (3, joints)
        if instant >= last:  # the controller holds the last point (at rest: validated)
            expected[1:] = 0.0
        for j, reference in enumerate(references):
            got = reference.derivatives([instant * 1e-9], 3)[:, 0]
            widths = np.diff([p.time_ns for p in points]) * 1e-9
            tolerance = 1e-9 * scale / np.array([1.0, min(widths), min(widths) ** 2])
            assert np.all(np.abs(got - expected[:, j]) <= tolerance), (instant, j)


VALID = _example()


def _with_point(index, **fields):
    points = list(VALID.points)
    points[index] = replace(points[index], **fields)
    return replace(VALID, points=tuple(points))


REFUSED = [
    (replace(VALID, joint_names=('a',)), 'does not name', True),
    (replace(VALID, joint_names=('a', 'c')), 'unknown joint', True),
    (replace(VALID, joint_names=('a', 'a')), 'repeat', False),
    (replace(VALID, joint_names=()), 'no joints', True),
    (replace(VALID, points=()), 'no points', True),
    (_with_point(3, time_from_start=VALID.points[2].time_from_start), 'strictly', True),
    (_with_point(2, positions=(0.1,)), '1 positions for 2 joints', True),
    (_with_point(2, velocities=(0.1,)), '1 velocities', True),
    (_with_point(2, accelerations=(0.1, 0.2, 0.3)), '3 accelerations', True),
    (_with_point(2, effort=(0.1, 0.2)), 'effort', True),
    (_with_point(-1, velocities=(0.0, 1e-3)), 'joint b velocity', True),
    (_with_point(-1, accelerations=(1e-3, 0.0)), 'joint a acceleration', False),
    (_with_point(0, velocities=(1e-3, 0.0)), 'first point', False),
    (_with_point(2, positions=(math.nan, 0.1)), 'finite', False),
    (_with_point(2, velocities=()), 'accelerations without velocities', False),
    (_with_point(2, positions=(3.5, 0.1)), 'outside', False),
    (_with_point(0, time_from_start=-0.1), '>= 0', False),
]


@pytest.mark.parametrize('trajectory, words, controller_refuses', REFUSED)
def test_validation_refuses_with_a_reason(trajectory, words, controller_refuses):
    reason = validate_trajectory(trajectory, JOINTS)
    assert reason is not None and words in reason
    with pytest.raises(TrajectoryRefused, match=words) as refusal:
        shape_trajectory(trajectory, JOINTS, 'ruckig+zv')
    assert isinstance(refusal.value, ValueError) and refusal.value.reason == reason
    # the rules the controller has refuse there too (test/jtc.py's port of them)
    points = [jtc.Point(int(round(p.time_from_start * 1e9)), p.positions, p.velocities,
                        p.accelerations, p.effort) for p in trajectory.points]
    theirs = jtc.validate(trajectory.joint_names, points, ['a', 'b'])
    assert (theirs is not None) == controller_refuses, theirs


def test_a_valid_trajectory_passes_both_validations():
    assert validate_trajectory(VALID, JOINTS) is None
    points = [jtc.Point(int(round(p.time_from_start * 1e9)), p.positions, p.velocities,
                        p.accelerations) for p in VALID.points]
    assert jtc.validate(VALID.joint_names, points, ['a', 'b']) is None
    assert FLOAT_EPSILON == jtc.FLOAT_EPSILON


def _brute_peaks(motion, count=20001):
    """Peak |v|, |a|, |j|: a dense grid and both sides of every event (ShapedMotion.evaluate)."""
    events = motion.event_times()
    times = np.concatenate([np.linspace(motion.start_time, motion.end_time, count),
                            events - 1e-9, events + 1e-9])
    return np.max(np.abs(motion.evaluate(times)[1:4]), axis=1)


def _limits(motion):
    return np.array(motion.limits.as_tuple())


@example_settings(6)
@given(st.floats(0.5, 1.0), st.sampled_from(['damped_jerk+zv', 'ruckig+zvd', 'quintic+mzv']))
def test_the_slowest_pace_needed_holds_every_limit_and_no_faster_one_does(duration, method):
    shaped = shape_trajectory(_example(duration), JOINTS, method)
    assert shaped.time_scale > 1.0  # a fast input: it had to be slowed down
    broken = []
    for motion in shaped.motions:
        brute = _brute_peaks(motion)
        peaks, _ = output_peaks(motion)
        assert np.all(brute <= peaks * (1 + 1e-9))          # output_peaks misses nothing
        assert np.all(peaks <= brute * (1 + 1e-5) + 1e-12)  # and finds what is there
        assert np.all(brute <= _limits(motion) * (1 + LIMIT_TOLERANCE))
        faster = replace(motion, reference=motion.reference.time_scaled(1 + 1e-3))
        broken.append(np.any(_brute_peaks(faster) > _limits(faster) * (1 + LIMIT_TOLERANCE)))
    assert any(broken)
    # the durations: the input's times the scale, plus the chain
    assert shaped.input_duration == pytest.approx(_example(duration).duration)
    span = shaped.motions[0].span
    assert shaped.duration == pytest.approx(duration * shaped.time_scale + span, rel=1e-9)


@example_settings(8)
@given(trajectories(fields='pva'), st.sampled_from(['damped_jerk+zv', 'ruckig+zv']))
def test_any_trajectory_is_shaped_from_its_start_to_its_end_within_every_limit(
        trajectory, method):
    names, points = trajectory
    unbounded = JointLimits(*LIMITS.as_tuple())  # (the pieces may overshoot the points)
    joints = [JointModel(name, unbounded, (Mode(2.0 + 3.0 * k, 0.02),))
              for k, name in enumerate(names)]
    shaped = shape_trajectory(_ours(names, points), joints, method)
    assert shaped.time_scale >= 1.0
    for j, motion in enumerate(shaped.motions):
        assert motion.start_position == points[0].positions[j]
        assert motion.goal == points[-1].positions[j]
        assert np.all(_brute_peaks(motion, 4001) <= _limits(motion) * (1 + LIMIT_TOLERANCE))
    end = points[-1].time_ns * 1e-9
    start = points[0].time_ns * 1e-9
    assert shaped.end_time == pytest.approx(start + (end - start) * shaped.time_scale
                                            + shaped.motions[0].span, rel=1e-9)


def test_a_slow_trajectory_is_not_scaled():
    shaped = shape_trajectory(_example(6.0), JOINTS, 'ruckig+zv')
    assert shaped.time_scale == 1.0


def _brute_deviation(shaped, count=1500, fine=20001, zoom=301):
    """
    Return (D, below, above): D the largest distance of output samples to input samples.

    The true value lies in [D - below, D + above]: the nearest input sample is at most
    sqrt(d^2 + (step / 2)^2) from a point at d from the curve (below), and between output
    samples the distance changes by at most the output's move (above, half the largest after
    zooming twice into the neighbourhoods of the three largest samples).
    """
    start = min(r.start_time for r in shaped.references)
    end = max(r.end_time for r in shaped.references)
    curve = np.stack([r.evaluate(np.linspace(start, end, fine)) for r in shaped.references], 1)

    def largest(times):
        output = np.stack([m.evaluate(times)[0] for m in shaped.motions], 1)
        gaps = [np.min(np.linalg.norm(chunk[:, None, :] - curve[None, :, :], axis=2), axis=1)
                for chunk in np.array_split(output, max(1, len(times) // 60))]
        moves = np.linalg.norm(np.diff(output, axis=0), axis=1)
        return np.concatenate(gaps), float(np.max(moves))

    times = np.linspace(shaped.start_time, shaped.end_time, count)
    distances, _ = largest(times)
    best, above = 0.0, 0.0
    for index in np.argsort(distances)[-3:]:
        grid = times
        for _ in range(2):  # zoom in twice on the largest sample
            window = grid[max(index - 1, 0)], grid[min(index + 1, len(grid) - 1)]
            grid = np.linspace(*window, zoom)
            near, move = largest(grid)
            index = int(np.argmax(near))
        best, above = max(best, float(np.max(near))), max(above, move / 2.0)
    step = float(np.max(np.linalg.norm(np.diff(curve, axis=0), axis=1)))
    return best, math.sqrt(best ** 2 + step ** 2 / 4.0) - best, above


@pytest.mark.parametrize('common', [True, False])
def test_path_deviation_against_brute_force(common):
    shaped = shape_trajectory(_example(2.0), JOINTS, 'damped_jerk+zv', common_chain=common)
    brute, below, above = _brute_deviation(shaped)
    assert shaped.path_deviation > 1e-3
    assert brute - below - 1e-7 <= shaped.path_deviation <= brute + above + 1e-7
    assert below + above < 3e-5 * brute


def test_one_chain_keeps_a_straight_path_exactly_and_per_joint_chains_do_not():
    # joint space line: b = -0.5 a, through waypoints with stops, p and v only (cubic)
    line = [TrajectoryPoint(t, (x, -0.5 * x), (v, -0.5 * v))
            for t, x, v in ((0.0, 0.0, 0.0), (0.4, 0.3, 1.0), (0.9, 0.5, 0.0), (1.5, 0.1, 0.0))]
    trajectory = JointTrajectory(('a', 'b'), tuple(line))
    common = shape_trajectory(trajectory, JOINTS, 'damped_jerk+zv')
    separate = shape_trajectory(trajectory, JOINTS, 'damped_jerk+zv', common_chain=False)
    assert common.path_deviation < 1e-9
    assert separate.path_deviation > 1e-3


def test_shaping_cancels_the_residual_vibration_of_the_input():
    shaped = shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv')
    for residual in shaped.residuals():
        assert residual.input_amplitude > 1e-5
        assert residual.percent < 1e-6
    # on a plant 5 % off the model: ZV's 1 - cos-like residual, far below the input's
    for residual in shaped.residuals(1.05):
        assert 1e-3 < residual.percent < 20.0


def test_a_trajectory_starting_elsewhere_is_joined_by_a_straight_line_from_rest():
    current = [(0.4, 0.0, 0.0), (-0.2, 0.0, 0.0)]
    shaped = shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv', current_states=current,
                              start_time=100.0)
    assert shaped.transition_duration > 0.0
    assert shaped.start_time == 100.0
    for motion, state in zip(shaped.motions, current):
        # (the jerk steps at the start, as ruckig's profiles do)
        assert motion.state_at(100.0)[:3] == pytest.approx(state, abs=1e-12)
    # the transition is the straight line to the first point
    times = np.linspace(100.0, 100.0 + shaped.transition_duration, 50)
    a, b = (r.evaluate(times) for r in shaped.references)
    assert np.allclose((a - 0.4) * 0.2, (b + 0.2) * -0.4, atol=1e-12)
    assert (a[-1], b[-1]) == pytest.approx((0.0, 0.0), abs=1e-12)
    for motion in shaped.motions:
        assert not motion.limit_violations()
    # the trajectory itself then starts: its deviation stays that of the trajectory
    assert shaped.path_deviation < 0.1


def test_a_trajectory_starting_where_the_joints_are_needs_no_transition():
    shaped = shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv',
                              current_states=[(1e-10, 0.0, 0.0), (0.0, 0.0, 0.0)])
    assert shaped.transition_duration == 0.0


def test_moving_joints_are_refused():
    with pytest.raises(TrajectoryRefused, match='moving'):
        shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv',
                         current_states=[(0.0, 0.1, 0.0), (0.0, 0.0, 0.0)])


def test_jumps_no_pace_can_bound_are_refused():
    positions_only = replace(VALID, points=tuple(
        replace(p, velocities=(), accelerations=()) for p in VALID.points))
    with pytest.raises(TrajectoryRefused, match='positions only'):
        shape_trajectory(positions_only, JOINTS, 'damped_jerk+zv')
    cubic = replace(VALID, points=tuple(replace(p, accelerations=()) for p in VALID.points))
    with pytest.raises(TrajectoryRefused, match='no accelerations'):
        shape_trajectory(cubic, JOINTS, 'ruckig+zv')
    # a smoothing filter bounds the jerk of a cubic's acceleration steps
    shaped = shape_trajectory(cubic, JOINTS, 'damped_jerk+zv')
    assert all(np.all(_brute_peaks(m) <= _limits(m) * (1 + LIMIT_TOLERANCE))
               for m in shaped.motions)


def test_path_deviation_of_the_input_itself_is_zero():
    shaped = shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv')
    unshaped = [replace(m, shaper=type(m.shaper)(np.ones(1), np.zeros(1)))
                for m in shaped.motions]
    assert path_deviation(unshaped, shaped.references) < 1e-7


def test_controller_points_reproduce_the_output():
    shaped = shape_trajectory(_example(2.0), JOINTS, 'ruckig+zv')
    points = shaped.controller_points()
    for j, motion in enumerate(shaped.motions):
        expected = motion.evaluate(points.times)[0]
        assert np.allclose(points.positions[:, j], expected, atol=1e-8)
    assert points.offsets_ns[-1] * 1e-9 == pytest.approx(shaped.duration, abs=1e-8)


def test_a_trajectory_message_is_read_as_the_controller_reads_it():
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory as Message, JointTrajectoryPoint
    message = Message(joint_names=['b', 'a'], points=[
        JointTrajectoryPoint(positions=[0.1, 0.2], time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=[0.3, 0.4], velocities=[0.0, 0.0],
                             time_from_start=Duration(sec=1, nanosec=250_000_000))])
    trajectory = JointTrajectory.from_message(message)
    assert trajectory.joint_names == ('b', 'a')
    assert [p.time_from_start for p in trajectory.points] == [0.0, 1.25]
    assert trajectory.points[1].positions == pytest.approx((0.3, 0.4))
    assert trajectory.points[0].velocities == () and trajectory.points[1].velocities == (0, 0)
    stamp, names, points = jtc.points_of(message)
    assert [p.time_ns * 1e-9 for p in points] == [p.time_from_start for p in trajectory.points]
