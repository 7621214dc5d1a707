"""trajectory_generator with frequency schedules: parameters, and goals planned for them."""
import math
import os
import pickle

from node_harness import CONFIG, load_config, SpinThread, wait_for, write_config
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from vibration_shaping_ros.core.auto import AutoPlanner
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import residual_amplitude
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_auto import ScheduledAutoPlanner
from vibration_shaping_ros.core.scheduled_planning import ScheduledPlanner
from vibration_shaping_ros.nodes.parameters import (generator_config_from_values,
                                                    generator_parameter_names, ParameterError,
                                                    scheduled_method)
from vibration_shaping_ros.nodes.planner_process import (MotionRef, PlannedMotion, PlanningService,
                                                         PlanRequest, Setup, WorkItem)
from vibration_shaping_ros.nodes.trajectory_generator import TrajectoryGenerator

SCHEDULED = CONFIG.parent / 'scheduled_arm.yaml'
LIMITS = {'max_velocity': 1.2, 'max_acceleration': 3.0, 'max_jerk': 30.0,
          'min_position': -2.0, 'max_position': 2.0}


def values(profile='damped_jerk', shaper='zv', **joint):
    """Return generator parameter values: joints a (two modes, scheduled as given), b (one)."""
    base = {'joint_names': ['a', 'b'], 'profile': profile, 'shaper': shaper,
            'joints.a.frequencies_hz': [2.5, 9.8], 'joints.a.damping_ratios': [0.02, 0.06],
            'joints.b.frequencies_hz': [6.5], 'joints.b.damping_ratios': [0.05]}
    for name in 'ab':
        base.update({f'joints.{name}.{key}': value for key, value in LIMITS.items()})
    base.update({f'joints.a.{key}': value for key, value in joint.items()})
    return base


# ---- parameters ------------------------------------------------------------------------------


def test_schedules_give_scheduled_planners():
    config = generator_config_from_values(values(frequency_scale_positions=[0.0, 1.0],
                                                 frequency_scale_factors=[1.0, 0.7]))
    planner = config.planners['a']
    assert isinstance(planner, ScheduledPlanner) and planner.method == 'damped_jerk+zv@phases'
    assert planner.scheduling_joint is None and config.scheduling_joints == ()
    assert isinstance(config.planners['b'], MotionPlanner)
    # pickles (it crosses to the planner process in a Setup) and plans as the core does
    copy = pickle.loads(pickle.dumps(planner))
    assert np.array_equal(copy.plan(0.0, 1.0).evaluate([0.3, 0.9]),
                          ScheduledPlanner('damped_jerk+zv@phases', config.joint('a').limits,
                                           config.joint('a').modes,
                                           config.joint('a').schedule).plan(0.0, 1.0)
                          .evaluate([0.3, 0.9]))
    other = generator_config_from_values(values('ruckig', 'zvd', frequency_scale_positions=[
        0.0, 1.0], frequency_scale_factors=[1.0, 0.7], frequency_scale_joint='b'))
    assert other.planners['a'].method == 'ruckig+zvd@phases'
    assert other.planners['a'].scheduling_joint == 'b' and other.scheduling_joints == ('b',)
    auto = generator_config_from_values(values('auto', frequency_scale_positions=[0.0, 1.0],
                                               frequency_scale_factors=[1.0, 0.7]))
    assert isinstance(auto.planners['a'], ScheduledAutoPlanner)
    assert not auto.planners['a'].optimal  # filter-based candidates, as without a schedule
    assert isinstance(auto.planners['b'], AutoPlanner)
    assert 'frequency x [0: 1, 1: 0.7]' in auto.describe()


@pytest.mark.parametrize('profile, where', [('ruckig', 'phases'), ('trapezoid', 'phases'),
                                            ('jerk_limited', 'phases'), ('cubic', 'end'),
                                            ('quintic', 'end'), ('damped_jerk', 'phases')])
def test_scheduled_method_of_each_profile(profile, where):
    assert scheduled_method(profile, 'zv') == f'{profile}+zv@{where}'


BAD_TABLES = {
    'factors not one per position': ({'frequency_scale_positions': [0.0, 1.0],
                                      'frequency_scale_factors': [1.0]},
                                     'frequency_scale_factors', 'one per position'),
    'positions decreasing': ({'frequency_scale_positions': [1.0, 0.0],
                              'frequency_scale_factors': [1.0, 0.7]},
                             'frequency_scale_positions', 'increase strictly'),
    'negative factor': ({'frequency_scale_positions': [0.0, 1.0],
                         'frequency_scale_factors': [1.0, -0.7]},
                        'frequency_scale_factors', '> 0'),
    'modes swap order': ({'frequency_scale_positions': [0.0, 1.0],
                          'frequency_scale_factors': [1.0, 1.0, 4.0, 1.0]},
                         'frequency_scale_factors', 'increasing order'),
    'damping 1.5': ({'frequency_scale_positions': [0.0, 1.0],
                     'frequency_scale_factors': [1.0, 0.7],
                     'frequency_scale_dampings': [0.1, 1.5]},
                    'frequency_scale_dampings', '0 <= z < 1'),
    'unknown scheduling joint': ({'frequency_scale_positions': [0.0, 1.0],
                                  'frequency_scale_factors': [1.0, 0.7],
                                  'frequency_scale_joint': 'c'},
                                 'frequency_scale_joint', 'not in joint_names'),
    'factors without positions': ({'frequency_scale_factors': [1.0, 0.7]},
                                  'frequency_scale_factors', 'needs'),
}


@pytest.mark.parametrize('case', sorted(BAD_TABLES))
def test_bad_tables_name_their_parameter(case):
    table, key, reason = BAD_TABLES[case]
    with pytest.raises(ParameterError) as raised:
        generator_config_from_values(values(**table))
    assert raised.value.parameter == f'joints.a.{key}', str(raised.value)
    assert reason in raised.value.reason


@pytest.mark.parametrize('synchronization', ['time', 'phase'])
def test_synchronization_refuses_schedules(synchronization):
    with pytest.raises(ParameterError, match=f"'synchronization': {synchronization} is not for "
                                             r'joints .*\(a\)'):
        generator_config_from_values(dict(values(frequency_scale_positions=[0.0, 1.0],
                                                 frequency_scale_factors=[1.0, 0.7]),
                                          synchronization=synchronization))


def generator(context, *files, namespace=None):
    arguments = ['--ros-args']
    for path in files:
        arguments += ['--params-file', str(path)]
    return TrajectoryGenerator(context=context, namespace=namespace, cli_args=arguments)


def test_the_example_overlay_and_its_parameters(rclpy_context, tmp_path):
    """scheduled_arm.yaml reaches the generator; bad tables are refused, at start or later."""
    from rclpy.parameter_client import AsyncParameterClient

    node = generator(rclpy_context, CONFIG, SCHEDULED, namespace=f'/vsr_sched_{os.getpid()}')
    probe = Node('probe', context=rclpy_context, namespace=f'/vsr_sched_{os.getpid()}')
    spinner = SpinThread(rclpy_context, node, probe)
    try:
        lift = node.config.planners['shoulder_lift']
        assert isinstance(lift, ScheduledPlanner) and lift.method == 'damped_jerk+zv@phases'
        assert lift.scheduling_joint == 'elbow'
        assert lift.schedule.factors.tolist() == [[0.7, 1.0], [1.0, 1.0], [0.7, 1.0]]
        assert isinstance(node.config.planners['elbow'], MotionPlanner)
        # every parameter is set (empty schedules too): the get_parameters service answers all
        client = AsyncParameterClient(probe, node.get_fully_qualified_name())
        assert client.wait_for_services(timeout_sec=10.0)
        names = generator_parameter_names(list(node.config.joint_names))
        assert 'joints.wrist.frequency_scale_positions' in names
        future = client.get_parameters(names)
        assert wait_for(future.done)
        assert len(future.result().values) == len(names)
        # a change is validated like the rest, and applied
        refused = node.set_parameters([Parameter('joints.shoulder_lift.frequency_scale_factors',
                                                 value=[0.7, 1.0])])[0]
        assert not refused.successful
        assert "'joints.shoulder_lift.frequency_scale_factors'" in refused.reason
        accepted = node.set_parameters_atomically([
            Parameter('joints.shoulder_lift.frequency_scale_positions', value=[0.0, 1.0]),
            Parameter('joints.shoulder_lift.frequency_scale_factors', value=[1.0, 0.8]),
            Parameter('joints.shoulder_lift.frequency_scale_joint', value='')])
        assert accepted.successful, accepted.reason
        assert node.config.joint('shoulder_lift').schedule.factors[:, 0].tolist() == [1.0, 0.8]
        assert node.config.scheduling_joints == ()
    finally:
        spinner.close()
    config = load_config()
    config['/**']['ros__parameters']['joints']['elbow'].update(
        frequency_scale_positions=[0.0], frequency_scale_factors=[0.0])
    with pytest.raises(ParameterError, match="'joints.elbow.frequency_scale_factors'"):
        generator(rclpy_context, write_config(tmp_path, config)).destroy_node()


# ---- goals -----------------------------------------------------------------------------------


class Goals:
    """A generator with the scheduled example arm and a probe publishing its goals."""

    def __init__(self, context):
        namespace = f'/vsr_sched_goals_{os.getpid()}'
        self.node = generator(context, CONFIG, SCHEDULED, namespace=namespace)
        self.probe = Node('probe', context=context, namespace=namespace)
        self.publisher = self.probe.create_publisher(JointState, 'trajectory_generator/goal', 10)
        self.spinner = SpinThread(context, self.node, self.probe)
        assert wait_for(lambda: self.publisher.get_subscription_count() > 0)

    def move(self, names, positions, timeout=20.0):
        """Send a goal, wait until it is planned and every joint rests; return the motions."""
        self.publisher.publish(JointState(name=list(names), position=list(positions)))
        assert wait_for(lambda: all(self.node.motions[name].goal == goal
                                    for name, goal in zip(names, positions)), timeout)
        motions = self.node.motions
        end = max(motions[name].end_time for name in names)
        assert wait_for(lambda: self.node.time_of(self.node.get_clock().now().nanoseconds)
                        > end + 0.05, timeout)
        return motions

    def close(self):
        self.spinner.close()


def test_goals_are_planned_for_the_schedule(rclpy_context):
    """
    shoulder_lift's modes follow the elbow: the plan is the core's for the elbow's pose.

    The simulated residual vibration (the simulator's plant of small_arm.yaml under the same
    schedule, the elbow at rest) is smaller than with the plan at the fixed frequencies.
    Position, velocity and acceleration are compared (a motion the stream starts late is
    shifted, which moves its breaks, where the jerk jumps, by rounding).
    """
    goals = Goals(rclpy_context)
    try:
        elbow = goals.move(['elbow'], [2.0])['elbow']
        lift = goals.move(['shoulder_lift'], [1.0])['shoulder_lift']
        config = goals.node.config.joint('shoulder_lift')
        expected = ScheduledPlanner('damped_jerk+zv@phases', config.limits, config.modes,
                                    config.schedule).following(elbow).plan(
                                        0.0, 1.0, lift.start_time)
        times = np.linspace(lift.start_time, lift.end_time + 0.1, 401)
        assert np.max(np.abs(lift.evaluate(times, 3) - expected.evaluate(times, 3))) <= 1e-12
        fixed = MotionPlanner('damped_jerk', config.limits, config.modes, 'zv').plan(
            0.0, 1.0, lift.start_time)
        simulated = load_config()['/**/flexible_axis_sim']['ros__parameters']['joints']
        plant_modes = [Mode(f, z) for f, z in zip(simulated['shoulder_lift']['frequencies_hz'],
                                                  simulated['shoulder_lift']['damping_ratios'])]
        plant = FlexibleAxis.from_modes(config.schedule.modes_at(plant_modes, 2.0))
        scheduled, unscheduled = residual_amplitude(plant, lift), residual_amplitude(plant, fixed)
        print(f'residual: scheduled {scheduled:.3e}, fixed frequencies {unscheduled:.3e}')
        assert scheduled < 0.25 * unscheduled
        # one goal for both: the elbow is planned first, the shoulder follows its new motion
        both = goals.move(['shoulder_lift', 'elbow'], [0.0, 0.5])
        expected = ScheduledPlanner('damped_jerk+zv@phases', config.limits, config.modes,
                                    config.schedule).following(both['elbow']).plan(
                                        1.0, 0.0, both['shoulder_lift'].start_time)
        times = np.linspace(both['shoulder_lift'].start_time,
                            both['shoulder_lift'].end_time + 0.1, 401)
        assert np.max(np.abs(both['shoulder_lift'].evaluate(times, 3)
                             - expected.evaluate(times, 3))) <= 1e-12
    finally:
        goals.close()


def test_replanned_scheduled_motions_stay_continuous():
    """A goal replaced mid-motion of a phase-wise shaped motion: continuous, within limits."""
    limits = JointLimits(**LIMITS)
    modes = (Mode(2.5, 0.02), Mode(9.8, 0.06))
    schedule = FrequencySchedule([-2.0, 0.0, 2.0], [[0.7, 1.0], [1.0, 1.0], [0.7, 1.0]])
    service = PlanningService()
    planners = {'a': ScheduledPlanner('ruckig+zvd@phases', limits, modes, schedule)}
    service.handle(Setup(1, ('a',), planners))
    rest = MotionRef(PlannedMotion.of(planners['a'].hold(0.0, 0.0), True).payload)
    first = service.handle(PlanRequest(1, 1, 0.0, 0.0, (WorkItem('a', rest, 1.5),)))
    motion = first.motions['a'].motion
    second = service.handle(PlanRequest(2, 1, 0.6, 0.6, (WorkItem('a', first.motions['a'].ref,
                                                                  -0.5),)))
    replanned = second.motions['a'].motion
    assert not second.failed and replanned.goal == -0.5 and not replanned.limit_violations()
    at = replanned.valid_from
    assert at >= 0.6
    before = motion.evaluate([at], 3)[:, 0]
    after = replanned.evaluate([at], 3)[:, 0]
    assert np.allclose(after, before, rtol=0.0, atol=1e-9)
    assert math.isclose(replanned.evaluate([replanned.end_time + 1.0], 1)[0, 0], -0.5)


def test_auto_chooses_for_the_schedule(rclpy_context):
    """Profile auto on the scheduled shoulder: the core's ScheduledAutoPlanner's choice."""
    goals = Goals(rclpy_context)
    try:
        assert goals.node.set_parameters([Parameter('profile', value='auto')])[0].successful
        elbow = goals.move(['elbow'], [-2.0])['elbow']
        lift = goals.move(['shoulder_lift'], [-0.8], timeout=60.0)['shoulder_lift']
        config = goals.node.config
        joint = config.joint('shoulder_lift')
        planner = config.planners['shoulder_lift']
        assert isinstance(planner, ScheduledAutoPlanner)
        expected = ScheduledAutoPlanner(joint.limits, joint.modes, joint.schedule,
                                        planner.tolerance, planner.uncertainty,
                                        optimal=False).following(elbow).plan(
                                            0.0, -0.8, lift.start_time)
        times = np.linspace(lift.start_time, lift.end_time + 0.1, 401)
        assert np.max(np.abs(lift.evaluate(times, 3) - expected.evaluate(times, 3))) <= 1e-12
    finally:
        goals.close()
