"""flexible_axis_sim with scheduled modes: parameters, and the stream against the core."""
import numpy as np
import pytest
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis
from vibration_shaping_ros.nodes.flexible_axis_sim import PlantStream, Setpoint
from vibration_shaping_ros.nodes.parameters import ParameterError, sim_config_from_values

MS = 1_000_000
NS = 1_000_000_000


def values(**joint):
    """Return the simulator parameter values of joints a (scheduled as given) and b (one mode)."""
    base = {'joint_names': ['a', 'b'],
            'joints.a.frequencies_hz': [3.0, 9.0], 'joints.a.damping_ratios': [0.02, 0.05],
            'joints.b.frequencies_hz': [6.0], 'joints.b.damping_ratios': [0.05]}
    base.update({f'joints.a.{key}': value for key, value in joint.items()})
    return base


def test_schedules_from_parameters():
    config = sim_config_from_values(values(frequency_scale_positions=[0.0, 1.0],
                                           frequency_scale_factors=[1.0, 0.7],
                                           frequency_scale_joint='b'))
    plant = config.plants['a']
    assert isinstance(plant, ScheduledAxis)
    assert plant.schedule.joint == 'b' and plant.schedule.factors[:, 0].tolist() == [1.0, 0.7]
    assert 'frequency x' in config.describe()
    per_mode = sim_config_from_values(values(frequency_scale_positions=[0.0, 1.0],
                                             frequency_scale_factors=[1.0, 1.0, 0.6, 0.8],
                                             frequency_scale_dampings=[0.02, 0.05, 0.04, 0.1]))
    schedule = per_mode.plants['a'].schedule
    assert schedule.joint is None and schedule.factors.tolist() == [[1.0, 1.0], [0.6, 0.8]]
    assert schedule.dampings.tolist() == [[0.02, 0.05], [0.04, 0.1]]
    assert sim_config_from_values(values()).plants['a'].__class__.__name__ == 'FlexibleAxis'


@pytest.mark.parametrize('positions, factors, extra, parameter', [
    ([0.0, 1.0], [1.0], {}, 'frequency_scale_factors'),
    ([1.0, 0.0], [1.0, 0.7], {}, 'frequency_scale_positions'),
    ([0.0, 1.0], [1.0, -0.7], {}, 'frequency_scale_factors'),
    ([0.0, 1.0], [1.0, 1.0, 4.0, 1.0], {}, 'frequency_scale_factors'),
    ([0.0, 1.0], [1.0, 0.7], {'frequency_scale_dampings': [0.1, 1.5]},
     'frequency_scale_dampings'),
    ([0.0, 1.0], [1.0, 0.7], {'frequency_scale_joint': 'c'}, 'frequency_scale_joint'),
    ([], [1.0, 0.7], {}, 'frequency_scale_factors'),
    ([0.0, 1.0], [1.0, 0.7], {'masses': [1.0], 'stiffnesses': [100.0]},
     'frequency_scale_positions'),
])
def test_bad_schedules_name_their_parameter(positions, factors, extra, parameter):
    with pytest.raises(ParameterError) as error:
        sim_config_from_values(values(frequency_scale_positions=positions,
                                      frequency_scale_factors=factors, **extra))
    assert error.value.parameter == f'joints.a.{parameter}'


def test_stream_follows_the_schedule_of_another_joint():
    # joint 0 scheduled by joint 1's position, joint 1 by its own; setpoints every 1 ms
    first = ScheduledAxis((Mode(3.0, 0.02), Mode(9.0, 0.05)),
                          FrequencySchedule([0.0, 1.0], [1.0, 0.6], joint='b'))
    second = ScheduledAxis((Mode(6.0, 0.05),), FrequencySchedule([-1.0, 0.0], [0.8, 1.0]))
    moves = [MotionPlanner('ruckig', JointLimits(1.0, 3.0, 30.0)).plan(0.0, 0.5, 0.0),
             MotionPlanner('ruckig', JointLimits(2.0, 6.0, 60.0)).plan(-0.8, 1.0, 0.1)]
    times = np.arange(0.0, 1.6, 1e-3)
    rows = np.array([move.evaluate(times)[:3] for move in moves])      # (joint, pva, time)
    stream = PlantStream([first, second], MS, 0, 500 * MS, scheduling=[1, 1])
    outputs = []
    for k, t in enumerate(times):
        assert stream.add(Setpoint(round(t * NS), rows[:, 0, k].copy(), rows[:, 1, k].copy(),
                                   rows[:, 2, k].copy())) is None
        outputs += stream.tick(round(t * NS))
    stamps = np.array([out.time_ns for out in outputs]) / NS
    assert len(stamps) == len(times) and np.allclose(stamps, times, atol=1e-9)
    deflections = np.array([out.deflections for out in outputs])
    for joint, plant in enumerate((first, second)):
        expected = plant.simulate(times, *rows[joint], scheduling=tuple(rows[1])).deflection
        assert np.max(np.abs(deflections[:, joint] - expected)) <= 1e-6 * np.max(
            np.abs(expected))
    # the load acceleration is the derivative of the load velocity (central differences)
    load_rate = np.array([out.velocities + out.deflection_rates for out in outputs])
    difference = (load_rate[2:] - load_rate[:-2]) / 2e-3
    acceleration = np.array([out.load_accelerations for out in outputs])[1:-1]
    assert np.max(np.abs(difference - acceleration)) <= 1e-3 * np.max(np.abs(acceleration))


def test_the_example_arm_with_a_scheduled_shoulder(rclpy_context):
    """config/scheduled_arm.yaml after small_arm.yaml: shoulder_lift follows the elbow."""
    from node_harness import CONFIG
    from vibration_shaping_ros.nodes.flexible_axis_sim import FlexibleAxisSim

    node = FlexibleAxisSim(context=rclpy_context, cli_args=[
        '--ros-args', '--params-file', str(CONFIG), '--params-file',
        str(CONFIG.parent / 'scheduled_arm.yaml')])
    try:
        plant = node.config.plants['shoulder_lift']
        assert isinstance(plant, ScheduledAxis) and plant.schedule.joint == 'elbow'
        assert plant.schedule.factors.tolist() == [[0.7, 1.0], [1.0, 1.0], [0.7, 1.0]]
        assert node.config.plants['elbow'].__class__.__name__ == 'FlexibleAxis'
    finally:
        node.destroy_node()
