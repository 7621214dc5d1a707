"""
Tests of the flexible_axis_sim node, of its ROS-free core (PlantStream) and of its parameters.

The expected deflections come from the core library, independently of the node's own stepping:
FlexibleAxis.simulate (one plant per joint) over the very setpoints the node received, read
between them with FlexibleAxis.state_within, and metrics.simulate_motion on the continuous
motion for the (small) error of sampling the motion at all.
"""
import math
import os
import signal
import subprocess
import sys
import time

if 'OPENBLAS_NUM_THREADS' not in os.environ:
    # Effective only before numpy loads: BLAS threads make the small matrix exponentials of
    # these tests ten times slower (a whole test run should export it, as the demo does).
    os.environ['OPENBLAS_NUM_THREADS'] = '1'

from builtin_interfaces.msg import Duration, Time
from installed import installed_executable
from node_harness import CONFIG, end_probe, load_config, NAMES, SpinThread, wait_for, write_config
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from scipy.interpolate import BPoly
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from vibration_shaping_ros.core import metrics
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.nodes.flexible_axis_sim import (
    FlexibleAxisSim,
    PlantStream,
    Setpoint,
    SetpointRejected,
    TrajectoryParser,
)
from vibration_shaping_ros.nodes.parameters import ParameterError, sim_config_from_values
from vibration_shaping_ros.nodes.runtime import make_executor
from vibration_shaping_ros.nodes.trajectory_generator import TrajectoryGenerator

GENERIC = '/**'
OWN = '/**/flexible_axis_sim'
NS = 1_000_000_000
MS = 1_000_000
EXACT = 1e-10  # rad: rounding only (deflections are a few mrad)


def plant_axes(config=None):
    """Return the simulator's plants straight from the YAML (node section over the generic one)."""
    config = config or load_config()
    axes = []
    for name in NAMES:
        joint = dict(config[GENERIC]['ros__parameters']['joints'][name])
        joint.update(config.get(OWN, {}).get('ros__parameters', {}).get('joints', {})
                     .get(name, {}))
        axes.append(FlexibleAxis.from_modes([Mode(f, z) for f, z in
                                             zip(joint['frequencies_hz'],
                                                 joint['damping_ratios'])]))
    return axes


def limits_of(name, config=None):
    joint = (config or load_config())[GENERIC]['ros__parameters']['joints'][name]
    return JointLimits(joint['max_velocity'], joint['max_acceleration'], joint['max_jerk'])


def motions(starts, goals, start_time):
    """Plain ruckig moves (the most vibration) of every joint, at relative times (s)."""
    return [MotionPlanner('ruckig', limits_of(name)).plan(start, goal, start_time)
            for name, start, goal in zip(NAMES, starts, goals)]


def jitter_ns(k):
    """Return a deterministic +-0.3 ms jitter of the setpoint instants."""
    return 0 if k == 0 else ((k * 7919) % 601 - 300) * 1000


def knot_times_ns(count, period_ns=2 * MS):
    return np.array([k * period_ns + jitter_ns(k) for k in range(count)], dtype=np.int64)


def setpoints_of(moves, times_ns, origin_ns=0, order='quintic'):
    rel = times_ns / NS
    rows = np.array([move.evaluate(rel)[:3] for move in moves])  # (joint, pva, time)
    points = []
    for k, t in enumerate(times_ns):
        points.append(Setpoint(int(origin_ns + t), rows[:, 0, k].copy(),
                               None if order == 'linear' else rows[:, 1, k].copy(),
                               rows[:, 2, k].copy() if order == 'quintic' else None))
    return points


# ---- the offline prediction ------------------------------------------------------------------


def segment_samples(points, joint, order):
    """Per interval the (p, v, a) at both ends as a joint_trajectory_controller interpolates."""
    samples = []
    for a, b in zip(points[:-1], points[1:]):
        h = (b.time_ns - a.time_ns) / NS
        p0, p1 = a.positions[joint], b.positions[joint]
        if order == 'quintic':
            s0 = (p0, a.velocities[joint], a.accelerations[joint])
            s1 = (p1, b.velocities[joint], b.accelerations[joint])
        elif order == 'cubic':
            v0, v1 = a.velocities[joint], b.velocities[joint]
            c2 = (3 * (p1 - p0) - (2 * v0 + v1) * h) / h ** 2
            c3 = (-2 * (p1 - p0) + (v0 + v1) * h) / h ** 3
            s0, s1 = (p0, v0, 2 * c2), (p1, v1, 2 * c2 + 6 * c3 * h)
        else:
            slope = (p1 - p0) / h
            s0, s1 = (p0, slope, 0.0), (p1, slope, 0.0)
        samples.append((h, s0, s1))
    return samples


def predicted_states(axis, points, joint, stamps_ns, order='quintic'):
    """States at stamps_ns of `axis` driven through `points`, from the core alone."""
    rel = np.array([p.time_ns - points[0].time_ns for p in points]) / NS
    if order == 'quintic':
        result = axis.simulate(rel, [p.positions[joint] for p in points],
                               [p.velocities[joint] for p in points],
                               [p.accelerations[joint] for p in points], keep_states=True)
        states = result.states
        samples = segment_samples(points, joint, order)
    else:  # step by step, with the velocity impulses of linear interpolation
        samples = segment_samples(points, joint, order)
        states = [axis.zero_state()]
        x = axis.zero_state()
        previous_v = 0.0 if order == 'linear' else points[0].velocities[joint]
        for h, s0, s1 in samples:
            x = x + axis.b * (s0[1] - previous_v)
            states[-1] = x
            x = axis.step(x, h, s0, s1)
            states.append(x)
            previous_v = s1[1]
    out = []
    for stamp in stamps_ns:
        i = int(np.searchsorted([p.time_ns for p in points], stamp, side='right')) - 1
        i = min(max(i, 0), len(samples) - 1)
        h, s0, s1 = samples[i]
        tau = (stamp - points[i].time_ns) / NS
        out.append(axis.state_within(states[i], h, s0, s1, tau))
    return np.array(out)


def predicted_deflection(axis, points, joint, stamps_ns, order='quintic'):
    """Deflection at stamps_ns of `axis` driven through `points`, from the core alone."""
    return axis.deflection(predicted_states(axis, points, joint, stamps_ns, order))


def predicted_load_acceleration(axis, points, joint, stamps_ns):
    """
    Load acceleration q1'' at stamps_ns through quintic `points` (axis None: a rigid joint).

    The actuator is the quintic Hermite interpolant built by scipy (BPoly.from_derivatives).
    """
    knots = np.array([p.time_ns - points[0].time_ns for p in points]) / NS
    actuator = BPoly.from_derivatives(knots, [[p.positions[joint], p.velocities[joint],
                                               p.accelerations[joint]] for p in points])
    acceleration = actuator.derivative(2)((np.asarray(stamps_ns) - points[0].time_ns) / NS)
    if axis is None:
        return acceleration
    states = predicted_states(axis, points, joint, stamps_ns)
    return acceleration + axis.deflection_acceleration(states, acceleration)


class Shifted:
    """A core motion seen on a time axis starting at `offset` s (the Motion protocol)."""

    def __init__(self, motion, offset):
        self._motion, self._offset = motion, offset
        self.start_time = motion.start_time - offset
        self.end_time = motion.end_time - offset
        self.start_position, self.goal = motion.start_position, motion.goal

    def evaluate(self, times):
        return self._motion.evaluate(np.asarray(times) + self._offset)

    def event_times(self):
        return np.asarray(self._motion.event_times()) - self._offset


def continuous_deflection(axis, motion, stamps_s, offset=0.0, t_after=0.0):
    """Deflection at stamps (s) for the continuous motion (metrics.simulate_motion, 0.1 ms)."""
    response = metrics.simulate_motion(axis, Shifted(motion, offset), step=1e-4, t_after=t_after)
    return np.interp(stamps_s, response.times, response.deflection)


# ---- ROS-free: PlantStream -------------------------------------------------------------------


def run_stream(stream, points, lag_ns=10 * MS):
    """Feed the points one by one, ticking the clock at each arrival; return the outputs."""
    outputs = []
    for point in points:
        assert stream.add(point) is None
        outputs += stream.tick(point.time_ns + lag_ns)
    return outputs


@pytest.mark.parametrize('order', ['quintic', 'cubic', 'linear'])
def test_stream_is_exact_for_each_interpolation(order):
    axes = plant_axes()
    moves = motions([0.2, -0.1, 0.0, 0.3], [1.0, 0.7, -1.2, 1.8], 0.05)
    points = setpoints_of(moves, knot_times_ns(700), 1_700_000_000 * NS + 123_456_789, order)
    stream = PlantStream(axes, MS, 10 * MS, 500 * MS)
    outputs = run_stream(stream, points)
    stamps = np.array([o.time_ns for o in outputs])
    assert np.all(np.diff(stamps) == MS) and np.all(stamps % MS == 0)
    assert stamps[0] >= points[0].time_ns and stamps[-1] <= points[-1].time_ns
    for joint, axis in enumerate(axes):
        simulated = np.array([o.deflections[joint] for o in outputs])
        expected = predicted_deflection(axis, points, joint, stamps, order)
        assert np.max(np.abs(expected)) > 1e-3  # a real vibration
        np.testing.assert_allclose(simulated, expected, rtol=0, atol=EXACT)


def test_stream_load_acceleration_is_exact():
    """q1'' of every joint (a rigid one too) is the core's, and the derivative of q1'."""
    axes = plant_axes()[:3] + [None]
    moves = motions([0.2, -0.1, 0.0, 0.3], [1.0, 0.7, -1.2, 1.8], 0.05)
    points = setpoints_of(moves, knot_times_ns(700), 1_700_000_000 * NS + 123_456_789)
    outputs = run_stream(PlantStream(axes, MS, 10 * MS, 500 * MS), points)
    stamps = np.array([o.time_ns for o in outputs])
    for joint, axis in enumerate(axes):
        simulated = np.array([o.load_accelerations[joint] for o in outputs])
        expected = predicted_load_acceleration(axis, points, joint, stamps)
        peak = np.max(np.abs(expected))
        assert peak > 1.0
        np.testing.assert_allclose(simulated, expected, rtol=0, atol=1e-9 * peak)
        # the central difference of the load velocity (1 ms apart) agrees to its own error
        velocity = np.array([o.velocities[joint] + o.deflection_rates[joint] for o in outputs])
        finite = (velocity[2:] - velocity[:-2]) / (2e-3)
        assert np.max(np.abs(finite - simulated[1:-1])) < 0.01 * peak


def test_stream_matches_the_continuous_motion():
    axes = plant_axes()
    moves = motions([0.0] * 4, [1.0, 0.8, 1.2, 1.5], 0.05)
    points = setpoints_of(moves, knot_times_ns(1200))
    outputs = run_stream(PlantStream(axes, MS, 10 * MS, 500 * MS), points)
    stamps = np.array([o.time_ns for o in outputs]) / NS
    for joint, axis in enumerate(axes):
        simulated = np.array([o.deflections[joint] for o in outputs])
        expected = continuous_deflection(axis, moves[joint], stamps, t_after=2.0)
        peak = np.max(np.abs(expected))
        assert np.max(np.abs(simulated - expected)) < 2e-5 * peak  # observed ~1e-6


def test_stream_rests_after_a_gap_and_recovers():
    axes = plant_axes()
    moves = motions([0.0] * 4, [1.0, 0.8, 1.2, 1.5], 0.0)
    points = setpoints_of(moves, knot_times_ns(250))  # dies at 0.5 s, mid-motion
    stream = PlantStream(axes, MS, 10 * MS, 500 * MS)
    outputs = run_stream(stream, points)
    last = points[-1]
    assert np.all(np.abs(last.velocities) > 0.1)
    states = []
    for joint, axis in enumerate(axes):
        rel = np.array([p.time_ns for p in points]) / NS
        result = axis.simulate(rel, [p.positions[joint] for p in points],
                               [p.velocities[joint] for p in points],
                               [p.accelerations[joint] for p in points])
        states.append(result.state - axis.b * last.velocities[joint])  # the dead stop
    clock = last.time_ns + 10 * MS
    rested = []
    while clock < last.time_ns + 1200 * MS:
        clock += MS
        rested += stream.tick(clock)
    assert stream.resting and stream.rests == 1
    stamps = np.array([o.time_ns for o in outputs + rested])
    assert np.all(np.diff(stamps) == MS)  # the output went on through the gap
    stamps = np.array([o.time_ns for o in rested])
    after = [o for o in rested if o.time_ns > last.time_ns]
    tau = np.array([o.time_ns - last.time_ns for o in after]) / NS
    for joint, axis in enumerate(axes):
        e, _ = axis.free_response(states[joint], tau)
        np.testing.assert_allclose([o.deflections[joint] for o in after], e, rtol=0, atol=EXACT)
        assert all(o.positions[joint] == last.positions[joint] and o.velocities[joint] == 0.0
                   for o in after)
    # a stale point is refused, a fresh stream is followed from the rest
    assert 'not later' in stream.add(points[-2])
    restart = setpoints_of(motions(last.positions, [0.0] * 4, 0.0), knot_times_ns(900),
                           origin_ns=clock + 5 * MS)
    outputs = run_stream(stream, restart)
    assert not stream.resting
    outputs += stream.tick(restart[-1].time_ns + 10 * MS + 3 * NS)
    values = np.array([o.deflections for o in outputs])
    assert np.all(np.isfinite(values)) and np.max(np.abs(values)) < 0.5
    assert np.allclose(outputs[-1].positions, 0.0, atol=1e-12)


def test_stream_drops_stale_points_and_survives_absurd_ones():
    axes = plant_axes()
    stream = PlantStream(axes, MS, 10 * MS, 500 * MS)
    assert stream.tick(5 * NS) == []  # nothing before the first setpoint
    zero = np.zeros(4)
    assert stream.add(Setpoint(NS, zero, zero, zero)) is None
    assert 'not later' in stream.add(Setpoint(NS, zero, zero, zero))
    assert 'not later' in stream.add(Setpoint(NS - 1, zero, zero, zero))
    huge = np.full(4, 1e9)
    assert stream.add(Setpoint(NS + 1, huge, huge, huge)) is None  # finite but absurd
    outputs = stream.tick(2 * NS)
    assert all(np.all(np.isfinite(o.deflections)) for o in outputs)
    assert stream.add(Setpoint(3 * NS, zero, zero, zero)) is None
    outputs = stream.tick(4 * NS)
    assert outputs and all(np.all(np.isfinite(o.deflections)) for o in outputs)


def test_stream_catches_up_in_bursts_and_skips_what_is_too_old():
    axes = plant_axes()
    moves = motions([0.0] * 4, [0.5] * 4, 0.0)
    points = setpoints_of(moves, knot_times_ns(400), origin_ns=100 * NS)
    stream = PlantStream(axes, MS, 10 * MS, 500 * MS, max_burst=50)
    for point in points:
        assert stream.add(point) is None
    now = points[-1].time_ns + 10 * MS
    bursts = [stream.tick(now + k * MS) for k in range(20)]
    assert max(len(b) for b in bursts) == 50
    stamps = np.array([o.time_ns for b in bursts for o in b])
    assert np.all(np.diff(stamps) == MS) and stream.skipped == 0
    assert stamps[0] == -(-points[0].time_ns // MS) * MS
    assert stamps[-1] == points[-1].time_ns // MS * MS  # caught up with the latest setpoint
    later = stream.tick(now + 60 * NS)  # a minute without ticks: skip, do not flood
    assert len(later) == 50 and stream.skipped > 50_000
    assert later[-1].time_ns == (now + 60 * NS - 10 * MS) // MS * MS


# ---- ROS-free: parsing -----------------------------------------------------------------------


def trajectory(names=NAMES, points=None, stamp_ns=5 * NS):
    message = JointTrajectory(joint_names=list(names))
    message.header.stamp = Time(sec=stamp_ns // NS, nanosec=stamp_ns % NS)
    if points is None:
        points = [JointTrajectoryPoint(positions=[0.1, 0.2, 0.3, 0.4],
                                       velocities=[0.0] * 4, accelerations=[0.0] * 4)]
    message.points = points
    return message


def point(positions=(0.1, 0.2, 0.3, 0.4), velocities=(), accelerations=(), at_ns=0):
    return JointTrajectoryPoint(positions=list(positions), velocities=list(velocities),
                                accelerations=list(accelerations),
                                time_from_start=Duration(sec=at_ns // NS, nanosec=at_ns % NS))


MALFORMED = {
    'unknown joint': (trajectory(NAMES + ['gripper']), 'unknown joint(s): gripper'),
    'missing joint': (trajectory(NAMES[:3]), 'missing joint(s): wrist'),
    'duplicated': (trajectory(NAMES[:3] + ['elbow']), 'duplicated joint name(s): elbow'),
    'no points': (trajectory(points=[]), 'no points'),
    'positions length': (trajectory(points=[point((0.1, 0.2))]), '2 positions for 4 joints'),
    'velocities length': (trajectory(points=[point(velocities=(0.0,))]),
                          '1 velocities for 4 joints'),
    'nan': (trajectory(points=[point((0.1, math.nan, 0.3, 0.4))]), 'not finite'),
    'inf velocity': (trajectory(points=[point(velocities=(0.0, 0.0, math.inf, 0.0))]),
                     'not finite'),
    'accelerations only': (trajectory(points=[point(accelerations=(0.0,) * 4)]),
                           'accelerations without velocities'),
    'not increasing': (trajectory(points=[point(at_ns=2 * MS), point(at_ns=2 * MS)]),
                       'does not increase'),
}


@pytest.mark.parametrize('case', sorted(MALFORMED))
def test_parser_refuses_malformed_messages(case):
    message, reason = MALFORMED[case]
    with pytest.raises(SetpointRejected, match=None) as error:
        TrajectoryParser(NAMES).parse(message, 7 * NS)
    assert reason in str(error.value)


def test_parser_places_points_and_reorders_joints():
    parser = TrajectoryParser(NAMES)
    message = trajectory(['wrist', 'elbow', 'shoulder_lift', 'shoulder_pan'],
                         [point((4.0, 3.0, 2.0, 1.0), (0.4, 0.3, 0.2, 0.1), at_ns=MS),
                          point((4.5, 3.5, 2.5, 1.5), at_ns=3 * MS)], stamp_ns=5 * NS)
    first, second = parser.parse(message, 7 * NS)
    assert first.time_ns == 5 * NS + MS and second.time_ns == 5 * NS + 3 * MS
    assert first.positions.tolist() == [1.0, 2.0, 3.0, 4.0]
    assert first.velocities.tolist() == [0.1, 0.2, 0.3, 0.4] and first.accelerations is None
    assert second.velocities is None
    # header.stamp zero: the arrival time, as a joint_trajectory_controller reads it
    (now,) = parser.parse(trajectory(stamp_ns=0), 7 * NS)
    assert now.time_ns == 7 * NS


# ---- parameters ------------------------------------------------------------------------------


def sim_values(**joints):
    values = {'joint_names': ['a']}
    for key, value in joints.items():
        values[f'joints.a.{key}'] = value
    return values


def test_sim_parameters_mass_chain_overrides_modes():
    config = sim_config_from_values(sim_values(frequencies_hz=[5.0], damping_ratios=[0.1],
                                               masses=[1.0, 0.5], stiffnesses=[400.0, 300.0],
                                               dampings=[0.5, 0.2]))
    plant = config.plants['a']
    expected = FlexibleAxis.from_mass_chain([1.0, 0.5], [400.0, 300.0], [0.5, 0.2])
    np.testing.assert_array_equal(plant.a, expected.a)
    assert len(config.joints[0].modes) == 2 and 'mass chain' in config.describe()
    assert sim_config_from_values(sim_values(masses=[1.0], stiffnesses=[100.0])).plants['a'] \
        .modes[0].damping == 0.0
    assert sim_config_from_values(sim_values()).plants['a'] is None  # rigid joint
    assert sim_config_from_values(sim_values()).rate_hz == 1000.0


BAD_SIM_VALUES = {
    'negative mass': ({'masses': [-1.0], 'stiffnesses': [1.0]}, 'joints.a.masses'),
    'zero stiffness': ({'masses': [1.0], 'stiffnesses': [0.0]}, 'joints.a.stiffnesses'),
    'negative damping': ({'masses': [1.0], 'stiffnesses': [1.0], 'dampings': [-1.0]},
                         'joints.a.dampings'),
    'overdamped': ({'masses': [1.0], 'stiffnesses': [1.0], 'dampings': [5.0]},
                   'joints.a.dampings'),
    'lengths': ({'masses': [1.0, 2.0], 'stiffnesses': [1.0]}, 'joints.a.stiffnesses'),
    'no masses': ({'stiffnesses': [1.0]}, 'joints.a.masses'),
    'bad damping ratio': ({'frequencies_hz': [5.0], 'damping_ratios': [1.5]},
                          'joints.a.damping_ratios'),
}


@pytest.mark.parametrize('case', sorted(BAD_SIM_VALUES))
def test_sim_parameters_refused(case):
    joints, name = BAD_SIM_VALUES[case]
    with pytest.raises(ParameterError) as error:
        sim_config_from_values(sim_values(**joints))
    assert error.value.parameter == name


@pytest.mark.parametrize('key,value', [('rate_hz', 0.0), ('rate_hz', math.inf),
                                       ('delay_s', -0.1), ('gap_timeout_s', 0.0),
                                       ('measurement_noise', -1e-3),
                                       ('measurement_noise', math.nan),
                                       ('acceleration_noise', -1.0), ('noise_seed', -1),
                                       ('noise_seed', 1.5)])
def test_sim_timing_parameters_refused(key, value):
    values = sim_values()
    values[key] = value
    with pytest.raises(ParameterError) as error:
        sim_config_from_values(values)
    assert error.value.parameter == key


def test_sim_node_reads_the_shared_yaml(rclpy_context):
    node = FlexibleAxisSim(context=rclpy_context,
                           cli_args=['--ros-args', '--params-file', str(CONFIG)])
    try:
        assert node.config.joint_names == tuple(NAMES)
        for joint, axis in zip(node.config.joints, plant_axes()):
            assert joint.modes == axis.modes  # the node section, not the generic one
        result = node.set_parameters([Parameter('joints.elbow.damping_ratios', value=[1.5])])
        assert not result[0].successful and 'joints.elbow.damping_ratios' in result[0].reason
        result = node.set_parameters([Parameter('joints.elbow.frequencies_hz', value=[7.0])])
        assert result[0].successful
        assert node.config.joints[2].modes == (Mode(7.0, 0.06),)
        assert node.stream.states()[2].shape == (2,)
        assert not node.set_parameters([Parameter('rate_hz', value=10.0)])[0].successful
    finally:
        node.destroy_node()


# ---- ROS: the node -----------------------------------------------------------------------------


class Harness:
    """Nodes spun by one executor in a background thread, and a probe that records."""

    def __init__(self, context, *nodes, states=True):
        self.probe = Node('sim_probe', context=context)
        self.deflection, self.joint_states, self.load, self.setpoints = [], [], [], []
        self.acceleration = []
        self.probe.create_subscription(JointState, '/flexible_axis_sim/deflection',
                                       self.deflection.append, 2000)
        if states:  # the actuator and the load too (3 kHz of callbacks more)
            self.probe.create_subscription(JointState, '/joint_states',
                                           self.joint_states.append, 2000)
            self.probe.create_subscription(JointState, '/flexible_axis_sim/load_state',
                                           self.load.append, 2000)
            self.probe.create_subscription(JointState, '/flexible_axis_sim/load_acceleration',
                                           self.acceleration.append, 2000)
        self.probe.create_subscription(JointTrajectory, '/joint_trajectory',
                                       self.setpoints.append, 2000)
        self.setpoint_pub = self.probe.create_publisher(JointTrajectory, '/joint_trajectory',
                                                        1000)
        self.goal_pub = self.probe.create_publisher(JointState, '/trajectory_generator/goal', 10)
        self._spinner = SpinThread(context, *nodes, self.probe)

    def now_ns(self):
        return self.probe.get_clock().now().nanoseconds

    def wait_for(self, predicate, timeout=10.0):
        return wait_for(predicate, timeout)

    def close(self):
        self._spinner.close()


def stamps_ns(messages):
    return np.array([m.header.stamp.sec * NS + m.header.stamp.nanosec for m in messages])


def sim_node(context, params_file=CONFIG, *extra):
    return FlexibleAxisSim(context=context, cli_args=['--ros-args', '--params-file',
                                                      str(params_file), *extra])


def one_point(setpoint, names=NAMES):
    message = JointTrajectory(joint_names=list(names))
    message.header.stamp = Time(sec=setpoint.time_ns // NS, nanosec=setpoint.time_ns % NS)
    message.points = [JointTrajectoryPoint(positions=setpoint.positions.tolist(),
                                           velocities=setpoint.velocities.tolist(),
                                           accelerations=setpoint.accelerations.tolist())]
    return message


def whole_message(points, times, origin):
    """One message stamped `origin` (ns) holding `points` at `times` (ns after it)."""
    message = JointTrajectory(joint_names=NAMES)
    message.header.stamp = Time(sec=origin // NS, nanosec=origin % NS)
    message.points = [JointTrajectoryPoint(
        positions=p.positions.tolist(), velocities=p.velocities.tolist(),
        accelerations=p.accelerations.tolist(),
        time_from_start=Duration(sec=int(t // NS), nanosec=int(t % NS)))
        for p, t in zip(points, times)]
    return message


def test_node_deflection_matches_the_offline_prediction(rclpy_context):
    """
    Feed a synthetic stream and compare the published deflection with the core's prediction.

    The first 0.3 s come in one message stamped in the past, then one point per message ahead
    of time, with malformed and stale messages in between.
    """
    sim = sim_node(rclpy_context)
    harness = Harness(rclpy_context, sim)
    try:
        assert harness.wait_for(lambda: harness.setpoint_pub.get_subscription_count() > 1)
        moves = motions([0.1, -0.2, 0.3, 0.0], [0.9, 0.5, -0.6, 1.4], 0.1)
        times = knot_times_ns(750)  # 1.5 s: the move and its free vibration
        origin = harness.now_ns() - 300 * MS
        points = setpoints_of(moves, times, origin)
        harness.setpoint_pub.publish(whole_message(points[:150], times[:150], origin))
        bad = [trajectory(NAMES + ['gripper']), trajectory(points=[point((0.1, math.nan,
                                                                          0.3, 0.4))]),
               trajectory(points=[point((0.1, 0.2))]), one_point(points[10])]
        sent = 150
        while sent < len(points):
            while sent < len(points) and points[sent].time_ns < harness.now_ns() + 100 * MS:
                harness.setpoint_pub.publish(one_point(points[sent]))
                if sent % 150 == 0:
                    harness.setpoint_pub.publish(bad[(sent // 150) % len(bad)])
                sent += 1
            time.sleep(0.002)
        # the last grid instant at or before the last setpoint must have been received
        last_instant = points[-1].time_ns // MS * MS
        assert harness.wait_for(lambda: harness.deflection and stamps_ns(
            harness.deflection[-1:])[0] >= last_instant, 30.0)
    finally:
        harness.close()
    assert sim.setpoints_accepted == len(points), (sim.drops, sim.setpoints_accepted)
    assert sum(sim.drops.values()) == 4 and sim.drops['point'] == 1
    # what came after the last setpoint (the free vibration) is not the subject here
    count = int(np.searchsorted(stamps_ns(harness.deflection), points[-1].time_ns, 'right'))
    for records in (harness.deflection, harness.joint_states, harness.load):
        del records[count:]
    stamps = stamps_ns(harness.deflection)
    assert np.all(np.diff(stamps) == MS)  # every instant of the grid, in order
    assert stamps[0] == -(-points[0].time_ns // MS) * MS
    assert stamps[-1] == last_instant
    assert np.array_equal(stamps, stamps_ns(harness.joint_states))
    assert np.array_equal(stamps, stamps_ns(harness.load))
    axes = plant_axes()
    for joint, axis in enumerate(axes):
        simulated = np.array([m.position[joint] for m in harness.deflection])
        rates = np.array([m.velocity[joint] for m in harness.deflection])
        expected = predicted_deflection(axis, points, joint, stamps)
        assert np.max(np.abs(expected)) > 1e-3
        np.testing.assert_allclose(simulated, expected, rtol=0, atol=EXACT)
        continuous = continuous_deflection(axis, moves[joint], (stamps - origin) / NS,
                                           t_after=2.0)
        assert np.max(np.abs(simulated - continuous)) < 2e-5 * np.max(np.abs(continuous))
        actuator = np.array([m.position[joint] for m in harness.joint_states])
        reference = moves[joint].evaluate((stamps - origin) / NS)[0]
        assert np.max(np.abs(actuator - reference)) < 1e-6
        load = np.array([m.position[joint] for m in harness.load])
        np.testing.assert_allclose(load, actuator + simulated, rtol=0, atol=1e-15)
        load_rate = np.array([m.velocity[joint] for m in harness.load])
        actuator_rate = np.array([m.velocity[joint] for m in harness.joint_states])
        np.testing.assert_allclose(load_rate, actuator_rate + rates, rtol=0, atol=1e-14)


def test_node_measurement_noise_and_load_acceleration(rclpy_context):
    """The published deflection and load acceleration are exact plus the seeded noise asked."""
    noise, acceleration_noise, seed = 2e-4, 0.05, 7
    sim = sim_node(rclpy_context, CONFIG, '-p', f'flexible_axis_sim:measurement_noise:={noise}',
                   '-p', f'flexible_axis_sim:acceleration_noise:={acceleration_noise}',
                   '-p', f'flexible_axis_sim:noise_seed:={seed}')
    harness = Harness(rclpy_context, sim)
    try:
        assert harness.wait_for(lambda: harness.setpoint_pub.get_subscription_count() > 1)
        moves = motions([0.1, -0.2, 0.3, 0.0], [0.9, 0.5, -0.6, 1.4], 0.1)
        times = knot_times_ns(600)
        origin = harness.now_ns() - 1300 * MS  # the whole move at once, in the past
        points = setpoints_of(moves, times, origin)
        harness.setpoint_pub.publish(whole_message(points, times, origin))
        last_instant = points[-1].time_ns // MS * MS
        assert harness.wait_for(lambda: len(harness.acceleration) > 0 and stamps_ns(
            harness.acceleration[-1:])[0] >= last_instant, 20.0)
    finally:
        harness.close()
    stamps = stamps_ns(harness.deflection)
    count = int(np.searchsorted(stamps, last_instant, 'right'))
    stamps = stamps[:count]
    assert np.array_equal(stamps, stamps_ns(harness.acceleration)[:count])
    assert np.all(np.diff(stamps) == MS)
    axes = plant_axes()
    deflection = np.array([m.position for m in harness.deflection[:count]])
    acceleration = np.array([m.position for m in harness.acceleration[:count]])
    exact_deflection = np.column_stack([predicted_deflection(axis, points, j, stamps)
                                        for j, axis in enumerate(axes)])
    exact_acceleration = np.column_stack([predicted_load_acceleration(axis, points, j, stamps)
                                          for j, axis in enumerate(axes)])
    generators = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2)]
    for measured, exact, std, generator in ((deflection, exact_deflection, noise, generators[0]),
                                            (acceleration, exact_acceleration,
                                             acceleration_noise, generators[1])):
        residual = measured - exact
        assert np.std(residual) == pytest.approx(std, rel=0.05)  # 2400 draws: ~1.5 % error
        assert abs(np.mean(residual)) < 4 * std / math.sqrt(residual.size)
        assert np.max(np.abs(exact)) > 10 * std  # a signal well above the noise
        # seeded: one draw per joint and message, from its own generator
        np.testing.assert_allclose(residual, std * generator.standard_normal(residual.shape),
                                   rtol=0, atol=1e-9 * np.max(np.abs(exact)))
    # the deflection rate, the actuator and the load states stay exact
    rates = np.array([m.velocity for m in harness.deflection[:count]])
    load = np.array([m.position for m in harness.load[:count]])
    actuator = np.array([m.position for m in harness.joint_states[:count]])
    np.testing.assert_allclose(load - actuator, exact_deflection, rtol=0, atol=EXACT)
    assert np.all(np.isfinite(rates))


def test_node_with_the_trajectory_generator(rclpy_context):
    generator = TrajectoryGenerator(context=rclpy_context,
                                    cli_args=['--ros-args', '--params-file', str(CONFIG),
                                              '-p', 'trajectory_generator:profile:=ruckig',
                                              '-p', 'trajectory_generator:shaper:=none'])
    # one executor thread serves all three nodes: keep the load modest
    sim = sim_node(rclpy_context, CONFIG, '-p', 'flexible_axis_sim:rate_hz:=500.0')
    harness = Harness(rclpy_context, generator, sim, states=False)
    goal = [0.6, 0.5, 0.8, 1.0]
    try:
        assert harness.wait_for(lambda: harness.goal_pub.get_subscription_count() > 0
                                and len(harness.deflection) > 50, 15.0)
        harness.goal_pub.publish(JointState(name=NAMES, position=goal))
        assert harness.wait_for(lambda: generator._goals_accepted == 1)
        origin_ns = generator.time_origin_ns  # the generator's motion time 0
        end = max(m.end_time for m in generator.motions.values())
        end_ns = origin_ns + int(end * NS) + 400 * MS
        assert harness.wait_for(lambda: stamps_ns(harness.deflection[-1:])[0] > end_ns, 30.0)
        motions_ = generator.motions
    finally:
        harness.close()
    start_ns = origin_ns + int(min(m.start_time for m in motions_.values()) * NS)
    # the setpoints from the last one before the goal on (at rest there: the plant is undeflected)
    stamps_all = stamps_ns(harness.setpoints)
    first = max(int(np.searchsorted(stamps_all, start_ns)) - 1, 0)
    points = [Setpoint(int(stamp), np.array(m.points[0].positions),
                       np.array(m.points[0].velocities), np.array(m.points[0].accelerations))
              for stamp, m in zip(stamps_all[first:], harness.setpoints[first:])]
    assert points[0].time_ns <= start_ns and np.all(points[0].velocities == 0.0)
    # At the instants actually stamped (a loaded machine skips periods: whatever they are),
    # the setpoints are the plan (the core's own evaluation there), and the simulator's
    # deflection is the plant's driven through the plan's states at those instants.
    times = np.array([(p.time_ns - origin_ns) / NS for p in points])
    states = np.array([motions_[name].evaluate(times, 3) for name in NAMES])  # joint, order, k
    planned = [Setpoint(p.time_ns, states[:, 0, k], states[:, 1, k], states[:, 2, k])
               for k, p in enumerate(points)]
    for point, plan in zip(points, planned):
        for field in ('positions', 'velocities', 'accelerations'):
            np.testing.assert_allclose(getattr(point, field), getattr(plan, field), rtol=0,
                                       atol=1e-9)
    window = [m for m in harness.deflection
              if points[0].time_ns <= stamps_ns([m])[0] <= points[-1].time_ns]
    stamps = stamps_ns(window)
    assert len(stamps) > 100
    # Where the stream kept its rate, the continuous motion too (500 Hz simulation costs little).
    regular = np.max(np.diff([p.time_ns for p in points])) < 10 * MS
    origin = (points[0].time_ns - origin_ns) / NS  # generator motion time of the first point
    for joint, (name, axis) in enumerate(zip(NAMES, plant_axes())):
        simulated = np.array([m.position[joint] for m in window])
        expected = predicted_deflection(axis, planned, joint, stamps)
        assert np.max(np.abs(expected)) > 1e-3
        np.testing.assert_allclose(simulated, expected, rtol=0, atol=EXACT)
        if regular:
            continuous = continuous_deflection(axis, motions_[name],
                                               (stamps - points[0].time_ns) / NS,
                                               offset=origin, t_after=1.0)
            assert np.max(np.abs(simulated - continuous)) < 5e-3 * np.max(np.abs(continuous))


def test_node_gap_restart_and_no_blow_up(rclpy_context, tmp_path):
    config = load_config()
    config[OWN]['ros__parameters']['gap_timeout_s'] = 0.3
    sim = sim_node(rclpy_context, write_config(tmp_path, config))
    harness = Harness(rclpy_context, sim)
    try:
        assert harness.wait_for(lambda: harness.setpoint_pub.get_subscription_count() > 1)

        def send(moves, count):
            """Send the setpoints of `count` knots from 20 ms on in one message; return them."""
            times, origin = knot_times_ns(count), harness.now_ns() + 20 * MS
            points = setpoints_of(moves, times, origin)
            harness.setpoint_pub.publish(whole_message(points, times, origin))
            return points

        # the publisher dies mid-motion (0.4 s into a ~1 s move)
        first = send(motions([0.0] * 4, [0.8] * 4, 0.05), 200)
        assert harness.wait_for(lambda: sim.stream.resting, 20.0)
        time.sleep(0.2)
        last = first[-1]
        # restarted: it starts where the actuator rests
        back = send(motions(last.positions, [0.0] * 4, 0.0), 800)
        assert harness.wait_for(lambda: stamps_ns(harness.deflection[-1:])[0]
                                >= back[-1].time_ns - MS, 20.0)
        assert sim.stream.rests >= 1  # (it rests again once the second stream ends)
    finally:
        harness.close()
    stamps = stamps_ns(harness.deflection)
    if sim.stream.skipped == 0:  # (the executor was never starved for MAX_BACKLOG_S)
        assert np.all(np.diff(stamps) == MS)  # the output never stopped
    rested = [m for m in harness.joint_states
              if last.time_ns < stamps_ns([m])[0] < back[0].time_ns]
    assert rested and all(list(m.position) == last.positions.tolist() and
                          not any(m.velocity) for m in rested)
    values = np.array([m.position for m in harness.deflection])
    assert np.all(np.isfinite(values)) and np.max(np.abs(values)) < 0.2
    assert np.max(np.abs(values[-1])) < np.max(np.abs(values))
    assert np.allclose(harness.joint_states[-1].position, 0.0, atol=1e-9)


# ---- the installed executable ------------------------------------------------------------------


def test_installed_executable_runs_and_stops_cleanly(rclpy_context, monkeypatch, tmp_path):
    executable, env = installed_executable(monkeypatch, 'flexible_axis_sim')
    process = subprocess.Popen([executable, '--ros-args', '--params-file', str(CONFIG)],
                               cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    probe = Node('e2e_sim_probe', context=rclpy_context)
    got = []
    probe.create_subscription(JointState, '/flexible_axis_sim/deflection', got.append, 100)
    publisher = probe.create_publisher(JointTrajectory, '/joint_trajectory', 10)
    executor = make_executor(rclpy_context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and len(got) < 20:
            assert process.poll() is None, process.stdout.read()
            message = trajectory(stamp_ns=probe.get_clock().now().nanoseconds)
            publisher.publish(message)
            executor.spin_once(timeout_sec=0.002)
        assert len(got) >= 20 and list(got[-1].name) == NAMES
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=15.0) == 0
    finally:
        end_probe(process, executor, probe)
    output = process.stdout.read()
    assert 'Traceback' not in output, output
    assert 'first setpoint' in output


def test_installed_executable_refuses_bad_parameters(monkeypatch, tmp_path):
    executable, env = installed_executable(monkeypatch, 'flexible_axis_sim')
    config = load_config()
    config[OWN]['ros__parameters']['joints']['elbow'].update(
        {'masses': [1.0, 2.0], 'stiffnesses': [100.0]})
    result = subprocess.run([executable, '--ros-args', '--params-file',
                             str(write_config(tmp_path, config))],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'Traceback' not in output, output
    assert "invalid parameter 'joints.elbow.stiffnesses'" in output
    assert sum('invalid parameter' in line for line in output.splitlines()) == 1


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))
