"""
Tests of the trajectory_generator node and of its parameter handling.

In-process tests spin the node with a probe node in a background thread; the end-to-end test
starts the INSTALLED executable (found as `ros2 run` finds it) in its own process.
"""
import itertools
import math
import os
import signal
import subprocess
import sys
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from installed import installed_executable
import jtc
from node_harness import (CONFIG, end_probe, load_config, NAMES, ROOT, spin_probe, SpinThread,
                          wait_for, write_config)
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.shaped_motion import LIMIT_TOLERANCE
from vibration_shaping_ros.nodes import planner_process, trajectory_generator
from vibration_shaping_ros.nodes.parameters import ParameterError
from vibration_shaping_ros.nodes.planner_process import BuildRequest
from vibration_shaping_ros.nodes.runtime import make_executor
from vibration_shaping_ros.nodes.trajectory_generator import (
    _Batch,
    PLANNED_MAX_DEFER,
    PLANNED_TRAJECTORY_QOS,
    TrajectoryGenerator,
)

TIGHT = 1e-9


_namespaces = itertools.count()


def unique_namespace():
    """Return a namespace of this test alone (even should another run share the domain)."""
    return f'/vsr_test_{os.getpid()}_{next(_namespaces)}'


def generator(context, params_file=CONFIG, namespace=None):
    return TrajectoryGenerator(context=context, namespace=namespace,
                               cli_args=['--ros-args', '--params-file', str(params_file)])


def duration_seconds(duration: Duration):
    return duration.sec + duration.nanosec * 1e-9


class Harness:
    """A generator and a probe node, spun by one executor in a background thread."""

    def __init__(self, context):
        self.context = context
        self.namespace = unique_namespace()
        self.node = node = generator(context, namespace=self.namespace)
        self.probe = Node('probe', context=context, namespace=self.namespace)
        self.setpoints = []
        self.plans = []
        self.diagnostics = []
        self.probe.create_subscription(JointTrajectory, 'joint_trajectory',
                                       self.setpoints.append, 100)
        self.probe.create_subscription(JointTrajectory, 'trajectory_generator/planned_trajectory',
                                       self.plans.append, PLANNED_TRAJECTORY_QOS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.goal_pub = self.probe.create_publisher(JointState, 'trajectory_generator/goal', 10)
        self.excitation_pub = self.probe.create_publisher(
            JointState, 'trajectory_generator/excitation_goal', 10)
        self._spinner = SpinThread(context, node, self.probe)
        assert self.wait_for(lambda: self.goal_pub.get_subscription_count() > 0
                             and self.excitation_pub.get_subscription_count() > 0
                             and self.setpoints), 'no discovery'

    def _on_diagnostics(self, message):
        # /diagnostics is global: keep this node's entries only
        own = self.node.get_fully_qualified_name()
        if message.status and message.status[0].hardware_id == own:
            self.diagnostics.append(message)

    def wait_for(self, predicate, timeout=10.0):
        return wait_for(predicate, timeout)

    def send(self, names, positions, excitation=False):
        """Publish a goal; return the count of accepted and rejected goals before it."""
        before = (self.node._goals_accepted, self.node._goals_rejected)
        publisher = self.excitation_pub if excitation else self.goal_pub
        publisher.publish(JointState(name=list(names), position=[float(p) for p in positions]))
        return before

    def send_and_wait(self, names, positions, accepted=True, excitation=False):
        done_a, done_r = self.send(names, positions, excitation)
        if accepted:
            ok = self.wait_for(lambda: self.node._goals_accepted > done_a)
        else:
            ok = self.wait_for(lambda: self.node._goals_rejected > done_r)
        assert ok, f'goal {names} {positions} not {"accepted" if accepted else "rejected"}'

    def last_status(self):
        assert self.wait_for(lambda: self.diagnostics), 'no diagnostics'
        status = self.diagnostics[-1].status[0]
        return status, {kv.key: kv.value for kv in status.values}

    def last_stamp_time(self):
        """Node motion time of the latest setpoint's stamp."""
        return self.node.stamp_time(self.setpoints[-1].header.stamp)

    def close(self):
        self._spinner.close()


@pytest.fixture
def harness(rclpy_context):
    h = Harness(rclpy_context)
    yield h
    h.close()


# ---- parameters -------------------------------------------------------------------------------


def test_parameters_from_yaml(rclpy_context):
    node = generator(rclpy_context)
    try:
        config = node.config
        assert list(config.joint_names) == NAMES
        assert (config.rate_hz, config.profile, config.shaper) == (500.0, 'damped_jerk', 'zv')
        assert config.initial_positions == (0.0, 0.0, 0.0, 0.0)
        lift = config.joint('shoulder_lift')
        assert [(m.frequency_hz, m.damping) for m in lift.modes] == [(2.5, 0.02), (9.8, 0.06)]
        assert lift.limits.as_tuple() == (1.2, 3.0, 30.0)
        assert (lift.limits.min_position, lift.limits.max_position) == (-2.0, 2.0)
        # the simulator's section (a slightly different plant) does not leak into the generator
        assert config.joint('elbow').modes[0].frequency_hz == 6.5
        descriptor = node.describe_parameter('joints.elbow.frequencies_hz')
        assert descriptor.type == Parameter.Type.DOUBLE_ARRAY.value and descriptor.description
        for name in ('rate_hz', 'profile', 'shaper', 'joint_names', 'initial_positions',
                     'joints.wrist.max_jerk', 'joints.wrist.min_position'):
            assert node.describe_parameter(name).description, name
    finally:
        node.destroy_node()


def _set(config, path, value):
    node = config
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


GENERIC = '/**'
OWN = '/**/trajectory_generator'
BAD_YAML = {
    'negative frequency': ((GENERIC, 'joints', 'elbow', 'frequencies_hz'), [-6.5],
                           'joints.elbow.frequencies_hz'),
    'damping 1.5': ((GENERIC, 'joints', 'elbow', 'damping_ratios'), [1.5],
                    'joints.elbow.damping_ratios'),
    'integer array': ((GENERIC, 'joints', 'wrist', 'frequencies_hz'), [17],
                      'joints.wrist.frequencies_hz'),
    'integer scalar': ((GENERIC, 'joints', 'wrist', 'max_velocity'), 3,
                       'joints.wrist.max_velocity'),
    'mismatched lengths': ((GENERIC, 'joints', 'shoulder_lift', 'damping_ratios'), [0.02],
                           'joints.shoulder_lift.damping_ratios'),
    'unknown profile': ((OWN, 'profile'), 'bang_bang', 'profile'),
    'unknown shaper': ((OWN, 'shaper'), 'zz', 'shaper'),
    'zero velocity limit': ((GENERIC, 'joints', 'elbow', 'max_velocity'), 0.0,
                            'joints.elbow.max_velocity'),
    'bounds inverted': ((GENERIC, 'joints', 'elbow', 'min_position'), 3.0,
                        'joints.elbow.min_position'),
    'initial outside bounds': ((OWN, 'initial_positions'), [0.0, 0.0, 2.7, 0.0],
                               'initial_positions'),
    'initial wrong length': ((OWN, 'initial_positions'), [0.0], 'initial_positions'),
    'negative rate': ((OWN, 'rate_hz'), -1.0, 'rate_hz'),
    'no joints': ((GENERIC, 'joint_names'), [], 'joint_names'),
    'duplicated joints': ((GENERIC, 'joint_names'), ['elbow', 'elbow'], 'joint_names'),
    'unknown synchronization': ((OWN, 'synchronization'), 'both', 'synchronization'),
    'the replaced synchronize_joints': ((OWN, 'synchronize_joints'), True,
                                        'synchronize_joints'),
    'a CPU that is not usable': ((OWN, 'planner_cpus'), [max(os.sched_getaffinity(0)) + 1],
                                 'planner_cpus'),
    'a CPU listed twice': ((OWN, 'stream_cpus'), [0, 0], 'stream_cpus'),
    'a negative CPU': ((OWN, 'stream_cpus'), [-1], 'stream_cpus'),
}


def _ros_path(path):
    return [path[0], 'ros__parameters', *path[1:]]


@pytest.mark.parametrize('case', sorted(BAD_YAML))
def test_bad_yaml_refused(rclpy_context, tmp_path, case):
    path, value, parameter = BAD_YAML[case]
    config = load_config()
    _set(config, _ros_path(path), value)
    with pytest.raises(ParameterError) as raised:
        generator(rclpy_context, write_config(tmp_path, config)).destroy_node()
    assert raised.value.parameter == parameter
    assert f"invalid parameter '{parameter}'" in str(raised.value)


def test_missing_limit_refused(rclpy_context, tmp_path):
    config = load_config()
    del config[GENERIC]['ros__parameters']['joints']['wrist']['max_jerk']
    with pytest.raises(ParameterError, match="'joints.wrist.max_jerk': is required"):
        generator(rclpy_context, write_config(tmp_path, config))


BAD_SET = {
    'negative frequency': ([Parameter('joints.elbow.frequencies_hz', value=[-1.0])],
                           'joints.elbow.frequencies_hz'),
    'damping 1.5': ([Parameter('joints.elbow.damping_ratios', value=[1.5])],
                    'joints.elbow.damping_ratios'),
    'integer array': ([Parameter('joints.elbow.frequencies_hz', value=[6, 7])], 'type'),
    'mismatched lengths': ([Parameter('joints.elbow.frequencies_hz', value=[6.5, 12.0])],
                           'joints.elbow.damping_ratios'),
    'unknown profile': ([Parameter('profile', value='bang_bang')], 'profile'),
    'unknown shaper': ([Parameter('shaper', value='zz')], 'shaper'),
    'negative jerk': ([Parameter('joints.wrist.max_jerk', value=-5.0)], 'joints.wrist.max_jerk'),
    'read-only rate': ([Parameter('rate_hz', value=100.0)], 'read-only'),
    'unknown synchronization': ([Parameter('synchronization', value='both')],
                                'choose from none, time, phase'),
    'synchronization not a string': ([Parameter('synchronization', value=True)], 'type'),
}


@pytest.mark.parametrize('case', sorted(BAD_SET))
def test_bad_set_parameters_refused(rclpy_context, case):
    parameters, reason = BAD_SET[case]
    node = generator(rclpy_context)
    try:
        before = node.config
        results = node.set_parameters(parameters)
        assert not results[0].successful
        assert reason in results[0].reason
        assert node.config is before
        for parameter in parameters:
            assert node.get_parameter(parameter.name).value != parameter.value
    finally:
        node.destroy_node()


def test_parameters_changed_together_atomically(rclpy_context):
    node = generator(rclpy_context)
    try:
        result = node.set_parameters_atomically([
            Parameter('joints.elbow.frequencies_hz', value=[6.0, 14.0]),
            Parameter('joints.elbow.damping_ratios', value=[0.05, 0.07])])
        assert result.successful, result.reason
        assert [m.frequency_hz for m in node.config.joint('elbow').modes] == [6.0, 14.0]
    finally:
        node.destroy_node()


def test_smoothed_profile_needs_a_mode(rclpy_context):
    node = generator(rclpy_context)
    try:
        result = node.set_parameters_atomically([
            Parameter('joints.elbow.frequencies_hz', Parameter.Type.DOUBLE_ARRAY, []),
            Parameter('joints.elbow.damping_ratios', Parameter.Type.DOUBLE_ARRAY, [])])
        assert not result.successful
        assert "invalid parameter 'joints.elbow.frequencies_hz'" in result.reason
        assert 'needs at least one mode' in result.reason
    finally:
        node.destroy_node()


def test_set_parameters_service(harness):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(harness.probe, harness.node.get_fully_qualified_name())
    assert client.wait_for_services(timeout_sec=10.0)

    def call(parameters):
        future = client.set_parameters(parameters)
        assert harness.wait_for(future.done)
        return future.result().results[0]

    refused = call([Parameter('joints.elbow.damping_ratios', value=[1.5])])
    assert not refused.successful
    assert "'joints.elbow.damping_ratios'" in refused.reason and '1.5' in refused.reason
    accepted = call([Parameter('shaper', value='zvd')])
    assert accepted.successful, accepted.reason
    assert harness.node.config.shaper == 'zvd'


# ---- goals -------------------------------------------------------------------------------------


REJECTIONS = {
    'empty': ([], [], 'empty goal'),
    'length mismatch': (['elbow', 'wrist'], [0.1], '2 joint names but 1 positions'),
    'duplicated': (['elbow', 'elbow'], [0.1, 0.2], 'duplicated joint name(s): elbow'),
    'unknown': (['elbow', 'gripper'], [0.1, 0.2], 'unknown joint(s): gripper'),
    'nan': (['elbow'], [math.nan], 'not finite'),
    'inf': (['wrist'], [math.inf], 'not finite'),
    'above bound': (['elbow'], [2.7], 'above max_position'),
    'below bound': (['shoulder_lift'], [-2.5], 'below min_position'),
}


def test_goal_rejections(harness):
    harness.send_and_wait(['shoulder_lift'], [1.0])
    for case, (names, positions, reason) in REJECTIONS.items():
        motions = harness.node.motions
        harness.send_and_wait(names, positions, accepted=False)
        assert harness.node._last_rejection is not None and reason in harness.node._last_rejection
        # a diagnostics entry on every rejection, with the reason
        assert harness.wait_for(
            lambda: reason in harness.last_status()[1]['last_rejection_reason']), case
        status, values = harness.last_status()
        assert values['last_goal_rejected'] == 'true', case
        assert status.level == status.WARN
        # the motion in progress is untouched
        assert all(harness.node.motions[n] is motions[n] for n in NAMES), case
    harness.send_and_wait(['wrist'], [0.2])
    assert harness.wait_for(lambda: harness.last_status()[1]['last_goal_rejected'] == 'false')


def _stream(harness, since=-math.inf, last=None):
    """(t, positions, velocities, accelerations) of the received setpoints, node time t."""
    rows = []
    messages = list(harness.setpoints)
    for message in messages[-last:] if last else messages:
        t = harness.node.stamp_time(message.header.stamp)
        if t < since:
            continue
        (point,) = message.points
        assert duration_seconds(point.time_from_start) == 0.0
        assert list(message.joint_names) == NAMES
        rows.append((t, list(point.positions), list(point.velocities),
                     list(point.accelerations)))
    return rows


def _check_stream_matches(rows, motions):
    assert rows
    for t, positions, velocities, accelerations in rows:
        for j, name in enumerate(NAMES):
            expected = motions[name].evaluate(np.array([t]))[:3, 0]
            actual = (positions[j], velocities[j], accelerations[j])
            assert np.allclose(actual, expected, rtol=0.0, atol=TIGHT), (t, name, actual,
                                                                         expected)


def test_stream_samples_the_core_motion_at_the_stamps(harness):
    start = harness.node._now()
    harness.send_and_wait(['shoulder_lift', 'elbow'], [0.8, -0.6])
    motions = harness.node.motions
    duration = max(m.end_time for m in motions.values()) - start
    assert harness.wait_for(
        lambda: harness.last_stamp_time() > start + duration + 0.05,
        timeout=duration + 10.0)
    rows = _stream(harness, since=start)
    _check_stream_matches(rows, motions)
    stamps = np.array([row[0] for row in rows])
    assert np.all(np.diff(stamps) > 0.0)
    # at rate_hz when the machine keeps up: timers skip late periods, and the values never
    # depend on how many ticks ran (only a sanity bound here: loaded machines are slow)
    assert len(rows) > 10
    final = rows[-1]
    assert final[1][1] == pytest.approx(0.8, abs=TIGHT)
    assert final[1][2] == pytest.approx(-0.6, abs=TIGHT)
    assert final[2] == [0.0] * 4
    # idle: the last setpoint is held
    count = len(harness.setpoints)
    assert harness.wait_for(lambda: len(harness.setpoints) > count + 20)
    assert _stream(harness, last=20)[-1][1] == final[1]


def test_goal_from_rest_is_streamed_from_its_first_instant(harness):
    """Planning time never skips the start of a motion: the first moving setpoint is small."""
    node = harness.node
    start = node._now()
    harness.send_and_wait(['elbow'], [1.2])
    motion = node.motions['elbow']
    assert motion.start_time >= start  # started when its plan was ready, not before
    assert harness.wait_for(lambda: harness.last_stamp_time()
                            > motion.start_time + 0.05)
    rows = [row for row in _stream(harness, since=start) if row[1][2] != 0.0]
    first_time, first_positions = rows[0][0], rows[0][1]
    # the first moving sample lies within the first moments of the motion: jerk-limited
    # growth from rest bounds the position by j t^3 / 6 (a generous 50 ms of it here)
    elapsed = first_time - motion.start_time
    limits = node.config.planners['elbow'].limits
    assert elapsed < 0.05 + 1e-9 or abs(first_positions[2]) <= limits.max_jerk * 0.05 ** 3 / 6
    assert abs(first_positions[2]) <= limits.max_jerk * max(elapsed, 0.05) ** 3 / 6


def test_goal_replaced_mid_motion_is_continuous_and_within_limits(harness):
    start = harness.node._now()
    harness.send_and_wait(['shoulder_lift'], [1.9])
    first = harness.node.motions['shoulder_lift']
    switch = first.start_time + 0.3 * first.duration
    assert harness.wait_for(lambda: harness.node._now() > switch, timeout=10.0)
    harness.send_and_wait(['shoulder_lift'], [-0.5])
    second = harness.node.motions['shoulder_lift']
    replan_time = second.valid_from
    assert first.start_time < replan_time < first.end_time, 'the goal did not land mid-motion'
    assert harness.wait_for(
        lambda: harness.last_stamp_time() > second.end_time + 0.05,
        timeout=second.end_time - harness.node._now() + 5.0)
    rows = _stream(harness, since=start)
    limits = harness.node.config.joint('shoulder_lift').limits
    scale = 1.0 + 1e-6
    j = NAMES.index('shoulder_lift')
    for (t0, p0, v0, a0), (t1, p1, v1, a1) in zip(rows, rows[1:]):
        motion = second if t1 >= replan_time else first
        expected = motion.evaluate(np.array([t1]))[:3, 0]
        where = f'at t = start + {t1 - start:.4f} s (replan at {replan_time - start:.4f} s)'
        assert np.allclose((p1[j], v1[j], a1[j]), expected, rtol=0.0, atol=TIGHT), where
        # t is the node's motion time (seconds since its start-up clock reading), exact to
        # rounding: the differences obey the limits with the library's tolerance.
        dt = t1 - t0 + 2.0 * np.spacing(t1)
        assert abs(v1[j]) <= limits.max_velocity * scale, where
        assert abs(a1[j]) <= limits.max_acceleration * scale, where
        assert abs(p1[j] - p0[j]) <= limits.max_velocity * dt * scale + TIGHT, where
        assert abs(v1[j] - v0[j]) <= limits.max_acceleration * dt * scale + TIGHT, where
        assert abs(a1[j] - a0[j]) <= limits.max_jerk * dt * scale + TIGHT, (
            where, (a1[j] - a0[j]) / dt)
    assert rows[-1][1][j] == pytest.approx(-0.5, abs=TIGHT)
    assert second.limit_violations() == ()
    # the stream crossed the switch while moving fast (it did not restart from rest)
    assert any(t < replan_time for t, *_ in rows) and any(t > replan_time for t, *_ in rows)
    assert abs(second.evaluate(np.array([replan_time]))[1, 0]) > 0.1


def test_planned_trajectory_is_valid_for_a_joint_trajectory_controller(harness):
    """
    The controller accepts the plan and, interpolating it, executes the planned motion.

    Interpolated as the controller does (the port in jtc.py): within 1e-7 of the move in
    position, and within the limits.
    """
    harness.send_and_wait(['shoulder_pan', 'wrist'], [0.7, -1.2])
    motions = harness.node.motions
    goal_time = harness.node._last_goal_time
    # a late subscriber still gets the last plan (transient local, depth 1)
    late = []
    harness.probe.create_subscription(JointTrajectory, 'trajectory_generator/planned_trajectory',
                                      late.append, PLANNED_TRAJECTORY_QOS)
    assert harness.wait_for(lambda: late)
    plan = late[-1]
    stamp, names, points = jtc.points_of(plan)
    assert names == NAMES
    assert jtc.validate(names, points, NAMES, stamp, stamp) is None
    # stamped at the instant the goal was planned at, its first point there
    assert harness.node.stamp_time(plan.header.stamp) == goal_time
    assert points[0].time_ns == 0
    end = max(m.end_time for m in motions.values())
    duration = points[-1].time_ns * 1e-9
    assert goal_time + duration >= end - 1e-9 and goal_time + duration < end + 1e-6
    assert len(points) < 0.5 * duration * 500.0  # fewer than one point per tick
    final = points[-1]
    assert final.velocities == [0.0] * 4 and final.accelerations == [0.0] * 4
    assert final.positions[0] == pytest.approx(0.7, abs=TIGHT)
    assert final.positions[3] == pytest.approx(-1.2, abs=TIGHT)
    controller = jtc.Trajectory(stamp, points, stamp, points[0])
    instants = np.linspace(0, points[-1].time_ns, 2001).astype(np.int64)
    commanded = np.array([controller.sample(stamp + int(k)) for k in instants])
    _, widths, _, c = controller.polynomials()
    peaks = jtc.segment_peaks(c, widths[:, None])  # (3, segments, joints): |v|, |a|, |j|
    for j, name in enumerate(NAMES):
        expected = motions[name].evaluate(goal_time + instants * 1e-9)
        span = max(np.ptp(expected[0]), 1e-3)
        assert np.max(np.abs(commanded[:, 0, j] - expected[0])) <= 1e-7 * span, name
        limits = motions[name].limits
        for k, limit in enumerate((limits.max_velocity, limits.max_acceleration,
                                   limits.max_jerk)):
            assert np.max(peaks[k, :, j]) <= limit * (1 + LIMIT_TOLERANCE), (name, k)


def test_parameter_change_waits_for_the_next_goal_from_rest(harness):
    node = harness.node
    harness.send_and_wait(['elbow'], [1.0])
    moving = node.motions['elbow']
    assert moving.smoothing is not None  # damped_jerk
    result = node.set_parameters([Parameter('profile', value='ruckig')])[0]
    assert result.successful, result.reason
    assert node.config.profile == 'ruckig'
    assert node.motions['elbow'] is moving  # the motion in progress is untouched
    harness.send_and_wait(['elbow'], [0.5])  # while moving: same filter chain, replanned
    replanned = node.motions['elbow']
    # the same filter chain (equal: the motions crossed from the planner process)
    assert replanned.smoothing == moving.smoothing and replanned.shaper == moving.shaper
    assert harness.wait_for(lambda: node._now() > replanned.end_time, timeout=10.0)
    harness.send_and_wait(['elbow'], [-0.5])  # from rest: the new parameters
    assert node.motions['elbow'].smoothing is None
    assert node.motions['elbow'].planner.family == 'ruckig'


def test_excitation_goal_is_unshaped_once_and_only_from_rest(harness):
    node = harness.node
    synchronized = node.set_parameters([Parameter('synchronization', value='time')])[0]
    assert synchronized.successful, synchronized.reason
    start = node._now()
    harness.send_and_wait(['shoulder_lift', 'elbow'], [0.8, -0.6], excitation=True)
    motions = node.motions
    for name, goal in (('shoulder_lift', 0.8), ('elbow', -0.6)):
        # exactly the time-optimal ruckig motion within the joint's limits, not synchronised
        limits = node.config.joint(name).limits
        expected = MotionPlanner('ruckig', limits).plan(0.0, goal, motions[name].start_time)
        motion = motions[name]
        assert motion.smoothing is None and len(motion.shaper.times) == 1
        assert motion.duration == pytest.approx(expected.duration, abs=1e-9)
        times = np.linspace(motion.start_time, motion.end_time, 201)
        assert np.allclose(motion.evaluate(times)[:3], expected.evaluate(times)[:3],
                           rtol=0.0, atol=TIGHT)
    assert abs(motions['shoulder_lift'].end_time - motions['elbow'].end_time) > 0.05
    # a joint that moves refuses an excitation goal, the whole goal; its motion goes on
    elbow = motions['elbow']
    assert harness.wait_for(lambda: harness.last_stamp_time() > elbow.start_time + 0.1
                            and node._in_flight is None)
    assert node._now() < elbow.end_time - 0.1, 'too late for the test: elbow stopped'
    harness.send_and_wait(['elbow', 'wrist'], [0.3, 0.3], accepted=False, excitation=True)
    assert 'excitation goal: shoulder_lift' not in node._last_rejection
    assert 'elbow not at rest' in node._last_rejection, node._last_rejection
    assert node.motions['elbow'] is motions['elbow']
    assert node.motions['wrist'].end_time < start  # wrist was not planned either
    assert harness.wait_for(lambda: harness.last_stamp_time() > max(
        m.end_time for m in motions.values()) + 0.05, timeout=10.0)
    rows = _stream(harness, since=start)
    _check_stream_matches(rows, motions)
    # the next goal from rest is planned with the parameters again: damped_jerk + zv
    harness.send_and_wait(['shoulder_lift'], [0.0])
    assert node.motions['shoulder_lift'].smoothing is not None  # the first mode
    assert len(node.motions['shoulder_lift'].shaper.times) == 2  # zv: the second mode
    assert node.config.profile == 'damped_jerk' and node.config.shaper == 'zv'


def test_synchronized_joints_arrive_together_and_the_stream_follows(harness):
    node = harness.node
    harness.send_and_wait(['elbow', 'wrist'], [0.4, -0.3])  # independent: different ends
    independent = node.motions
    assert abs(independent['elbow'].end_time - independent['wrist'].end_time) > 0.05
    assert harness.wait_for(lambda: node._now() > max(m.end_time for m in
                                                      independent.values()) + 0.05)
    result = node.set_parameters([Parameter('synchronization', value='time')])[0]
    assert result.successful, result.reason
    start = node._now()
    harness.send_and_wait(['shoulder_pan', 'shoulder_lift', 'elbow', 'wrist'],
                          [0.9, -0.4, -0.5, 0.6])
    motions = node.motions
    ends = [motion.end_time for motion in motions.values()]
    assert max(ends) - min(ends) < 1e-9  # all four arrive together
    assert all(motion.limit_violations() == () for motion in motions.values())
    assert harness.wait_for(lambda: harness.last_stamp_time() > max(ends) + 0.05,
                            timeout=max(ends) - node._now() + 10.0)
    rows = _stream(harness, since=start)
    _check_stream_matches(rows, motions)
    assert rows[-1][1] == pytest.approx([0.9, -0.4, -0.5, 0.6], abs=TIGHT)


def test_phase_goals_move_on_the_straight_line_and_replans_stay_on_it(harness):
    """With phase the stream is on the line; a goal on it keeps phase, one off it is time."""
    node = harness.node
    result = node.set_parameters([Parameter('synchronization', value='phase')])[0]
    assert result.successful, result.reason
    start = node._now()
    goals = [0.9, -0.4, -0.5, 0.6]
    harness.send_and_wait(NAMES, goals)
    motions = node.motions
    assert len({m.end_time for m in motions.values()}) == 1
    assert harness.wait_for(lambda: harness.last_status()[1]['last_synchronization'] == 'phase',
                            timeout=3.0)
    assert harness.wait_for(lambda: harness.last_status()[1]['path_deviation'] != '',
                            timeout=3.0)
    assert float(harness.last_status()[1]['path_deviation']) < 1e-8
    # halfway, a goal on the line (75 % of the way): phase again
    middle = start + 0.5 * (max(m.end_time for m in motions.values()) - start)
    assert harness.wait_for(lambda: node._now() > middle, timeout=10.0)
    along = [0.75 * goal for goal in goals]
    harness.send_and_wait(NAMES, along)
    replanned = node.motions
    assert all(not math.isinf(m.valid_from) for m in replanned.values())
    ends = [m.end_time for m in replanned.values()]
    assert max(ends) - min(ends) < 1e-9
    assert harness.wait_for(lambda: harness.last_stamp_time() > max(ends) + 0.05,
                            timeout=max(ends) - node._now() + 10.0)
    # (through the end: the last setpoint, stamped after it, rests at the new goals)
    rows = _stream(harness, since=start)
    assert rows[-1][0] > max(ends)
    positions = np.array([row[1] for row in rows])
    progress = positions[:, 0] / goals[0]  # from 0 (the start of every joint) along the line
    np.testing.assert_allclose(positions, progress[:, None] * np.array(goals), rtol=0,
                               atol=1e-9)
    assert positions[-1] == pytest.approx(along, abs=TIGHT)
    assert harness.last_status()[1]['last_synchronization'] == 'phase'
    # off the line while moving: per joint ('time'), logged
    harness.send_and_wait(NAMES, [0.0, 0.0, 0.0, 0.0])
    middle = node._now() + 0.3
    assert harness.wait_for(lambda: node._now() > middle, timeout=10.0)
    harness.send_and_wait(NAMES, [0.3, 0.1, -0.2, 0.0])
    assert harness.wait_for(lambda: harness.last_status()[1]['last_synchronization'] == 'time',
                            timeout=3.0)


def test_phase_refuses_a_shaper_of_too_many_impulses(rclpy_context):
    node = generator(rclpy_context)
    try:
        result = node.set_parameters_atomically([Parameter('synchronization', value='phase'),
                                                 Parameter('shaper', value='zvd')])
        assert not result.successful and 'impulses' in result.reason, result.reason
        assert node.config.synchronization == 'none'
        result = node.set_parameters_atomically([Parameter('synchronization', value='phase'),
                                                 Parameter('profile', value='auto')])
        assert not result.successful and 'auto' in result.reason, result.reason
    finally:
        node.destroy_node()


def _trajectory_message(trajectory):
    """Return the trajectory_msgs/JointTrajectory of a core trajectory_shaping one."""
    from trajectory_msgs.msg import JointTrajectoryPoint

    message = JointTrajectory(joint_names=list(trajectory.joint_names))
    for point in trajectory.points:
        seconds, nanoseconds = divmod(round(point.time_from_start * 1e9), 10 ** 9)
        message.points.append(JointTrajectoryPoint(
            positions=list(point.positions), velocities=list(point.velocities),
            accelerations=list(point.accelerations),
            time_from_start=Duration(sec=int(seconds), nanosec=int(nanoseconds))))
    return message


def test_a_given_trajectory_is_shaped_and_streamed(harness):
    """~/trajectory: the core's shaped trajectory, streamed; refusals say why."""
    from vibration_shaping_ros.core.trajectory_shaping import shape_trajectory
    from vibration_shaping_ros.tools.shape import read_trajectory

    node = harness.node
    publisher = harness.probe.create_publisher(JointTrajectory, 'trajectory_generator/trajectory',
                                               10)
    assert harness.wait_for(lambda: publisher.get_subscription_count() > 0)
    trajectory = read_trajectory(str(ROOT / 'config' / 'example_trajectory.yaml'))
    accepted, rejected = node._goals_accepted, node._goals_rejected
    publisher.publish(_trajectory_message(trajectory))
    assert harness.wait_for(lambda: node._goals_accepted > accepted, timeout=60.0), \
        node._last_rejection
    motions = node.motions
    start = motions[NAMES[0]].start_time
    expected = shape_trajectory(trajectory, node.config.joints, 'damped_jerk+zv',
                                [(0.0, 0.0, 0.0)] * 4)
    times = np.linspace(0.0, expected.end_time + 0.2, 801)
    for name, motion in zip(NAMES, expected.motions):
        assert motions[name].start_time == start
        np.testing.assert_allclose(motions[name].evaluate(start + times),
                                   motion.evaluate(times), rtol=0, atol=1e-9)
        assert motions[name].goal == trajectory.points[-1].positions[NAMES.index(name)]
    status = harness.wait_for(
        lambda: harness.last_status()[1]['trajectory_path_deviation'] != '', timeout=5.0)
    assert status
    values = harness.last_status()[1]
    assert float(values['trajectory_time_scale']) == pytest.approx(expected.time_scale)
    assert float(values['trajectory_path_deviation']) == pytest.approx(expected.path_deviation,
                                                                       rel=1e-3)
    # while it moves, another is refused (shaped from rest only), the motion untouched
    publisher.publish(_trajectory_message(trajectory))
    assert harness.wait_for(lambda: node._goals_rejected > rejected)
    assert 'not at rest' in node._last_rejection and node.motions == motions
    # the stream is the shaped motion
    assert harness.wait_for(lambda: harness.last_stamp_time() > start + expected.end_time + 0.05,
                            timeout=expected.end_time + 10.0)
    rows = _stream(harness, since=start)
    _check_stream_matches(rows, motions)
    # what the controller would refuse, refused (with the reason), nothing moves
    bad = _trajectory_message(trajectory)
    bad.points[3].time_from_start = bad.points[2].time_from_start
    partial = _trajectory_message(trajectory)
    partial.joint_names = partial.joint_names[:3]
    for message, reason in ((bad, 'strictly increasing'), (partial, 'does not name joints')):
        rejected = node._goals_rejected
        publisher.publish(message)
        assert harness.wait_for(lambda: node._goals_rejected > rejected)
        assert reason in node._last_rejection and 'trajectory refused' in node._last_rejection
        assert node.motions == motions


def test_planned_trajectory_waits_while_goals_wait(harness, monkeypatch):
    """~/planned_trajectory is built when no goal waits for the planner, or once overdue."""
    node = harness.node
    harness.send_and_wait(['elbow'], [0.6])
    assert harness.wait_for(lambda: harness.plans)
    sent = []
    monkeypatch.setattr(node.planner, 'send', lambda message: sent.append(message) or True)
    with node._lock:
        node._in_flight = _Batch(0, 0, {}, 0, 0.0, 0.02)  # a batch the planner is planning
        node._pending = {'wrist': (0.3, 1000)}  # and a goal waiting for the next one
        node._planned_due, node._build_in_flight = True, False
        node._planned_wanted = time.monotonic()
        node._dispatch()
        assert sent == []  # the goals first
        node._planned_wanted = time.monotonic() - PLANNED_MAX_DEFER - 0.01
        node._dispatch()
        assert len(sent) == 1 and isinstance(sent[0], BuildRequest)  # overdue
        assert set(sent[0].schedules) == set(NAMES) and node._build_in_flight
        node._dispatch()
        assert len(sent) == 1  # one build at a time
        node._in_flight, node._pending, node._build_in_flight = None, {}, False


def test_planner_killed_the_stream_goes_on_and_goals_wait_for_its_return(rclpy_context,
                                                                         monkeypatch):
    """
    Kill -9 the planner process mid-motion: the stream goes on, goals wait for its return.

    The stream finishes the motions, /diagnostics reports the fault, goals are refused with
    the reason until the planner is back, then accepted.
    """
    monkeypatch.setattr(planner_process, 'RESTART_PAUSE_S', 1.0)  # a window to send a goal
    harness = Harness(rclpy_context)
    try:
        node = harness.node
        harness.send_and_wait(['shoulder_lift', 'elbow'], [1.1, -0.9])
        moving = node.motions
        first = node.planner.pid
        os.kill(first, signal.SIGKILL)
        assert harness.wait_for(lambda: node.planner.state == 'restarting')
        fault = f'planner process {first} exited (status -9)'
        assert node.planner.last_fault == fault
        harness.send_and_wait(['wrist'], [0.5], accepted=False)
        assert node._last_rejection == (f'planner process restarting after a fault ({fault}): '
                                        'goal not planned')
        assert harness.wait_for(lambda: any(
            {kv.key: kv.value for kv in m.status[0].values}['planner_state'] == 'restarting'
            for m in harness.diagnostics))
        status = next(m.status[0] for m in reversed(harness.diagnostics) if {
            kv.key: kv.value for kv in m.status[0].values}['planner_state'] == 'restarting')
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == status.ERROR and 'planner process restarting' in status.message
        assert values['planner_last_fault'] == fault
        # the stream went on: the motions in progress, sampled at the stamps, to their goals
        end = max(motion.end_time for motion in moving.values())
        assert harness.wait_for(lambda: harness.last_stamp_time() > end + 0.05, 20.0)
        rows = _stream(harness, since=min(m.start_time for m in moving.values()))
        _check_stream_matches(rows, moving)
        assert rows[-1][1][1:3] == pytest.approx([1.1, -0.9], abs=TIGHT)
        # back: a new process, goals accepted again
        assert harness.wait_for(lambda: node.planner.ready, 60.0)
        assert node.planner.pid != first and node.planner.restarts == 1
        harness.send_and_wait(['wrist'], [0.5])
        assert harness.wait_for(lambda: abs(harness.setpoints[-1].points[0].positions[3] - 0.5)
                                < TIGHT, 20.0)
        assert harness.wait_for(lambda: harness.last_status()[1]['planner_state'] == 'ready')
        assert harness.last_status()[1]['planner_restarts'] == '1'
    finally:
        harness.close()


def test_planner_hung_is_killed_and_its_goal_refused(rclpy_context, monkeypatch):
    """A planner that stops answering (SIGSTOP) is killed after PLANNER_TIMEOUT, restarted."""
    monkeypatch.setattr(trajectory_generator, 'PLANNER_TIMEOUT', 1.0)
    harness = Harness(rclpy_context)
    first = harness.node.planner.pid
    try:
        node = harness.node
        assert harness.wait_for(lambda: node.planner.ready, 60.0)
        os.kill(first, signal.SIGSTOP)
        began = time.monotonic()
        harness.send_and_wait(['elbow'], [0.4], accepted=False)
        assert time.monotonic() - began >= 1.0
        fault = f'planner process {first} hung (no reply for 1 s); killed'
        assert node._last_rejection == f'planner process failed ({fault}): goal not planned'
        count = len(harness.setpoints)
        assert harness.wait_for(lambda: len(harness.setpoints) > count + 50)  # streaming
        assert harness.wait_for(lambda: node.planner.ready, 60.0)
        harness.send_and_wait(['elbow'], [0.4])
    finally:
        try:
            os.kill(first, signal.SIGKILL)
        except ProcessLookupError:
            pass
        harness.close()


def test_diagnostics_report_state(harness):
    status, values = harness.last_status()
    assert status.message.startswith('idle') and status.level == status.OK
    assert values['profile'] == 'damped_jerk' and values['shaper'] == 'zv'
    assert values['last_goal_rejected'] == 'false'
    harness.send_and_wait(['elbow'], [1.2])
    assert harness.wait_for(lambda: harness.last_status()[0].message.startswith('moving'),
                            timeout=3.0)
    status, values = harness.last_status()
    assert status.message.startswith('moving') and 'elbow' in values['moving_joints']
    assert float(values['planned_duration_s']) > 0.1
    assert values['planner.elbow'].startswith('damped_jerk')
    # the ~/planned_trajectory published: its points and how close the controller follows it
    assert harness.wait_for(lambda: int(harness.last_status()[1]['planned_points']) > 2,
                            timeout=3.0)
    status, values = harness.last_status()
    assert values['planned_interpolation'] == 'quintic'
    assert values['planned_built_ahead'] == 'false'  # (the first build: nothing was before)
    bound = dict(item.split() for item in values['planned_error_bound'].split(', '))
    assert list(bound) == ['position', 'velocity', 'acceleration', 'jerk']
    assert 0.0 <= float(bound['position']) <= 1e-7
    # and periodically, back to idle at the end
    assert harness.wait_for(lambda: harness.last_status()[0].message.startswith('idle'),
                            timeout=float(values['planned_duration_s']) + 3.0)


def test_launch_file_describes_both_nodes():
    launch = pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    import importlib.util
    spec = importlib.util.spec_from_file_location('launch_file',
                                                  ROOT / 'launch' / 'vibration_shaping.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert isinstance(module.generate_launch_description(), launch.LaunchDescription)


# ---- the installed executable ------------------------------------------------------------------


def test_installed_executable_end_to_end(rclpy_context, monkeypatch, tmp_path):
    executable, env = installed_executable(monkeypatch, 'trajectory_generator')
    out, err = open(tmp_path / 'stdout', 'w+'), open(tmp_path / 'stderr', 'w+')
    namespace = unique_namespace()
    # the namespace also checks that the YAML's node sections match a namespaced node
    process = subprocess.Popen([executable, '--ros-args', '--params-file', str(CONFIG),
                                '-r', f'__ns:={namespace}'],
                               cwd=tmp_path, env=env, stdout=out, stderr=err)
    probe = Node('e2e_probe', context=rclpy_context, namespace=namespace)
    setpoints, plans = [], []
    probe.create_subscription(JointTrajectory, 'joint_trajectory', setpoints.append, 100)
    probe.create_subscription(JointTrajectory, 'trajectory_generator/planned_trajectory',
                              plans.append, PLANNED_TRAJECTORY_QOS)
    goal_pub = probe.create_publisher(JointState, 'trajectory_generator/goal', 10)
    executor = make_executor(rclpy_context)
    executor.add_node(probe)

    def elbow_at(target):
        return bool(setpoints) and abs(setpoints[-1].points[0].positions[2] - target) < TIGHT

    def output():
        out.seek(0)
        err.seek(0)
        return out.read() + err.read()

    try:
        assert spin_probe(executor, lambda: goal_pub.get_subscription_count() > 0 and setpoints,
                          30.0, process), \
            'no setpoints from the installed node'
        assert list(setpoints[-1].joint_names) == NAMES
        goal_pub.publish(JointState(name=['elbow'], position=[0.5]))
        assert spin_probe(executor, lambda: plans and elbow_at(0.5), 15.0, process), output()
        assert plans[-1].points[-1].positions[2] == pytest.approx(0.5, abs=TIGHT)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=15.0) == 0, output()
        text = output()
    finally:
        end_probe(process, executor, probe)
        out.close()
        err.close()
    assert 'Traceback' not in text, text
    assert 'goal elbow=0.5' in text, text
    assert 'profile=damped_jerk shaper=zv rate_hz=500' in text, text  # its YAML section


def allowed_cpus(pid, task=None):
    """Return the Cpus_allowed_list of a process (or one of its threads) from /proc."""
    path = f'/proc/{pid}/status' if task is None else f'/proc/{pid}/task/{task}/status'
    with open(path) as stream:
        for line in stream:
            if line.startswith('Cpus_allowed_list:'):
                return line.split(':', 1)[1].strip()
    raise AssertionError(f'no Cpus_allowed_list in {path}')


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason='needs two usable CPUs')
def test_installed_executable_pins_its_processes(rclpy_context, monkeypatch, tmp_path):
    """stream_cpus, planner_cpus: every thread of the node on one CPU, the planner on another."""
    from rclpy.parameter_client import AsyncParameterClient

    stream, planner = sorted(os.sched_getaffinity(0))[:2]
    executable, env = installed_executable(monkeypatch, 'trajectory_generator')
    namespace = unique_namespace()
    process = subprocess.Popen([executable, '--ros-args', '--params-file', str(CONFIG),
                                '-r', f'__ns:={namespace}', '-p', f'stream_cpus:=[{stream}]',
                                '-p', f'planner_cpus:=[{planner}]'],
                               cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    probe = Node('pin_probe', context=rclpy_context, namespace=namespace)
    setpoints = []
    probe.create_subscription(JointTrajectory, 'joint_trajectory', setpoints.append, 100)
    executor = make_executor(rclpy_context)
    executor.add_node(probe)
    try:
        assert spin_probe(executor, lambda: setpoints and planner_processes(process.pid), 30.0,
                          process)
        children = planner_processes(process.pid)
        assert len(children) == 1
        threads = os.listdir(f'/proc/{process.pid}/task')
        assert len(threads) > 1  # (the middleware's and the planner reader's too)
        assert {allowed_cpus(process.pid, task) for task in threads} == {str(stream)}
        # the planner: moved at its start, every thread of its own once it has its Setup

        def planner_on(cpus):
            return {allowed_cpus(children[0], task)
                    for task in os.listdir(f'/proc/{children[0]}/task')} == {cpus}

        assert wait_for(lambda: planner_on(str(planner)), timeout=30.0)
        # changed at run time: both move at once (empty: every CPU usable at the start)
        client = AsyncParameterClient(probe, f'{namespace}/trajectory_generator')
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters_atomically([
            Parameter('stream_cpus', Parameter.Type.INTEGER_ARRAY, []),
            Parameter('planner_cpus', value=[stream])])
        assert spin_probe(executor, future.done, 10.0, process)
        assert future.result().result.successful, future.result().result.reason
        assert wait_for(lambda: planner_on(str(stream)), timeout=10.0)
        everywhere = allowed_cpus(os.getpid())  # (this test's own, never pinned)
        assert {allowed_cpus(process.pid, task)
                for task in os.listdir(f'/proc/{process.pid}/task')} == {everywhere}
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=15.0)
        finally:
            end_probe(process, executor, probe)


def planner_processes(parent):
    """Pids of the live planner processes started by process `parent` (the process table)."""
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                argv = stream.read().split(b'\0')[:-1]
        except OSError:
            continue
        if (b'vibration_shaping_ros.nodes.planner_process' in argv
                and argv[-1] == str(parent).encode()):
            found.append(int(entry))
    return found


@pytest.mark.parametrize('stop', ['ctrl-c', 'sigkill'])
def test_installed_executable_leaves_no_planner_process(monkeypatch, tmp_path, stop):
    """
    Stop the node by Ctrl-C or SIGKILL: no planner process is left in the process table.

    Ctrl-C (SIGINT to the process group) ends the node and its planner process cleanly;
    SIGKILL of the node ends the planner process too (its socket closes).
    """
    executable, env = installed_executable(monkeypatch, 'trajectory_generator')
    out = open(tmp_path / 'out', 'w+')
    process = subprocess.Popen([executable, '--ros-args', '--params-file', str(CONFIG),
                                '-r', f'__ns:={unique_namespace()}'], cwd=tmp_path, env=env,
                               stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert wait_for(lambda: planner_processes(process.pid), 60.0, process)
        (planner,) = planner_processes(process.pid)
        # once it is up (imports done, waiting for requests)
        assert wait_for(lambda: f'planner process {planner} ready' in (tmp_path / 'out')
                        .read_text(), 60.0, process)
        if stop == 'ctrl-c':
            os.killpg(process.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
            assert process.wait(timeout=20.0) == 0
        else:
            process.kill()
            process.wait(timeout=10.0)
        assert wait_for(lambda: not planner_processes(process.pid), 10.0), \
            f'planner process {planner} left behind'
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pid in planner_processes(process.pid):
            os.kill(pid, signal.SIGKILL)
        out.seek(0)
        text = out.read()
        out.close()
    assert 'Traceback' not in text, text


def test_installed_executable_refuses_bad_parameters(monkeypatch, tmp_path):
    executable, env = installed_executable(monkeypatch, 'trajectory_generator')
    config = load_config()
    config[GENERIC]['ros__parameters']['joints']['elbow']['damping_ratios'] = [1.5]
    result = subprocess.run([executable, '--ros-args', '--params-file',
                             str(write_config(tmp_path, config))],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'Traceback' not in output, output
    assert "invalid parameter 'joints.elbow.damping_ratios'" in output
    assert sum('invalid parameter' in line for line in output.splitlines()) == 1


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))
