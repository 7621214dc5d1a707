"""
Tests of `vibration-shaping tune` against the installed nodes (found as `ros2 run` finds them).

The simulated plant is deliberately far off the generator's model (10 to 25 % in frequency). The
expectations come from the plant's true modes, independently of the tool: the identified
modes against them, and the verification move's settle time against the core's settle_time of
the same move planned with the true modes (profile and shaper of the YAML) and simulated on
the true plant.
"""
import os
import signal
import subprocess
import time

from installed import installed_executable
from node_harness import load_config, SpinThread, wait_for, write_config
import pytest
from rclpy.node import Node
from vibration_shaping_ros.cli import main as cli_main
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import settle_time
from vibration_shaping_ros.tools.tune import tune, TuneError, TuneOptions
import yaml

GENERIC = '/**'
SIM = '/**/flexible_axis_sim'
TOLERANCE = 1e-4
# The plant: modes 10 to 25 % off the YAML's (shoulder_lift 2.5, 9.8 Hz; elbow 6.5 Hz), damping
# higher; a little measurement noise, as a real encoder has.
PLANT = {'shoulder_lift': (Mode(2.15, 0.03), Mode(8.5, 0.07)),
         'elbow': (Mode(7.6, 0.06),)}
NOISE = 1e-6  # rad


def plant_config(tmp_path):
    config = load_config()
    sim = config[SIM]['ros__parameters']
    for joint, modes in PLANT.items():
        sim['joints'][joint] = {'frequencies_hz': [m.frequency_hz for m in modes],
                                'damping_ratios': [m.damping for m in modes]}
    sim['measurement_noise'] = NOISE
    return write_config(tmp_path, config, 'plant.yaml')


class Nodes:
    """The installed flexible_axis_sim and trajectory_generator in a namespace of their own."""

    def __init__(self, monkeypatch, tmp_path, context):
        self.namespace = f'/vsr_tune_{os.getpid()}_{time.monotonic_ns() % 100000}'
        self.generator = f'{self.namespace}/trajectory_generator'
        params = plant_config(tmp_path)
        self.processes = []
        self.logs = []
        for name in ('flexible_axis_sim', 'trajectory_generator'):
            executable, env = installed_executable(monkeypatch, name)
            log = open(tmp_path / f'{name}.log', 'w+')
            self.logs.append(log)
            self.processes.append(subprocess.Popen(
                [executable, '--ros-args', '--params-file', str(params),
                 '-r', f'__ns:={self.namespace}'],
                env=env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path))
        self.env = env
        self.node = Node('tune_test_probe', context=context, namespace=self.namespace)
        from rclpy.parameter_client import AsyncParameterClient

        self.parameters = AsyncParameterClient(self.node, self.generator)
        self.events = []
        from rcl_interfaces.msg import ParameterEvent
        from trajectory_msgs.msg import JointTrajectory

        self.setpoints = []
        self.node.create_subscription(ParameterEvent, '/parameter_events', self._on_event, 50)
        self.node.create_subscription(JointTrajectory, 'joint_trajectory', self.setpoints.append,
                                      1000)
        self._spinner = SpinThread(context, self.node)

    def _on_event(self, event):
        if event.node == self.generator and event.changed_parameters:
            self.events.append(event)

    def spin_until(self, predicate, timeout):
        for process in self.processes:
            assert process.poll() is None, self.output()
        return wait_for(predicate, timeout)

    def modes(self, joint):
        names = [f'joints.{joint}.frequencies_hz', f'joints.{joint}.damping_ratios']
        future = self.parameters.get_parameters(names)
        assert self.spin_until(future.done, 10.0)
        frequencies, dampings = (list(v.double_array_value) for v in future.result().values)
        return [Mode(f, z) for f, z in zip(frequencies, dampings)]

    def output(self):
        text = ''
        for log in self.logs:
            log.seek(0)
            text += log.read()
        return text

    def close(self):
        try:
            for process in self.processes:
                if process.poll() is None:
                    process.send_signal(signal.SIGINT)
            for process in self.processes:
                try:
                    assert process.wait(timeout=15.0) == 0, self.output()
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
                    raise
            assert 'Traceback' not in self.output(), self.output()
        finally:
            self._spinner.close()
            for log in self.logs:
                log.close()


@pytest.fixture
def nodes(rclpy_context, monkeypatch, tmp_path):
    running = Nodes(monkeypatch, tmp_path, rclpy_context)
    assert running.spin_until(lambda: running.parameters.services_are_ready()
                              and running.setpoints, 60.0), running.output()
    yield running
    running.close()


def limits_of(joint):
    values = load_config()[GENERIC]['ros__parameters']['joints'][joint]
    return JointLimits(values['max_velocity'], values['max_acceleration'], values['max_jerk'],
                       values.get('min_position'), values.get('max_position'))


def exact_model_settle(joint, start, goal):
    """Settle time of the move planned with the TRUE modes (the YAML's method) on the plant."""
    method = load_config()['/**/trajectory_generator']['ros__parameters']
    planner = MotionPlanner(method['profile'], limits_of(joint), PLANT[joint], method['shaper'])
    return settle_time(FlexibleAxis.from_modes(PLANT[joint]), planner.plan(start, goal, 0.0),
                       TOLERANCE)


def test_one_tune_cycle_finds_the_modes_and_the_settle_time(nodes, rclpy_context, tmp_path):
    out_path = tmp_path / 'tune.txt'
    yaml_path = tmp_path / 'modes.yaml'
    before = {joint: nodes.modes(joint) for joint in PLANT}
    with open(out_path, 'w+') as out:
        result = tune(TuneOptions(joints=tuple(PLANT), generator=nodes.generator,
                                  response=f'{nodes.namespace}/flexible_axis_sim/deflection',
                                  write_yaml=yaml_path), out, context=rclpy_context)
        out.seek(0)
        text = out.read()
    assert result.verified and result.applied, text
    for joint, modes in PLANT.items():
        found = result.identified[joint].modes
        assert len(found) == len(modes), text
        for mode, true in zip(found, modes):
            assert mode.frequency_hz == pytest.approx(true.frequency_hz, rel=0.005), text
            assert mode.damping == pytest.approx(true.damping, rel=0.15), text
        # the generator has them now, to the digits written
        applied = nodes.modes(joint)
        assert applied != before[joint]
        for mode, true in zip(applied, found):
            assert mode.frequency_hz == pytest.approx(true.frequency_hz, rel=1e-5)
            assert mode.damping == pytest.approx(true.damping, rel=1e-5)
        # the verification move settles as fast as the exact plant model allows
        exact = exact_model_settle(joint, *result.moves['after'][joint])
        assert result.after.settles[joint] == pytest.approx(exact, rel=0.05), (joint, text)
        assert result.before.settles[joint] > result.after.settles[joint], text
        assert result.after.residuals[joint] < TOLERANCE, text
    # the far-off model left more than ten times the vibration of the tuned one
    assert result.before.residuals['shoulder_lift'] > 10 * result.after.residuals['shoulder_lift']
    # the parameters changed twice at most (never, here, back) and only at rest
    assert len(nodes.events) == 1, nodes.events
    check_changes_at_rest(nodes)
    # the fragment loads as the generator's parameters
    written = yaml.safe_load(yaml_path.read_text())[GENERIC]['ros__parameters']['joints']
    for joint in PLANT:
        assert written[joint]['frequencies_hz'] == pytest.approx(
            [m.frequency_hz for m in result.identified[joint].modes], rel=1e-5)
        assert all(isinstance(z, float) for z in written[joint]['damping_ratios'])
    # the joints are back where they started
    assert nodes.spin_until(lambda: list(nodes.setpoints[-1].points[0].velocities)
                            == [0.0] * 4, 10.0)
    assert list(nodes.setpoints[-1].points[0].positions) == [0.0] * 4


def check_changes_at_rest(nodes):
    """Every parameter change of the generator came between two setpoints at rest."""
    stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in nodes.setpoints]
    assert nodes.events
    for event in nodes.events:
        at = event.stamp.sec * 10 ** 9 + event.stamp.nanosec
        after = next(i for i, stamp in enumerate(stamps) if stamp > at)
        assert after > 0 and stamps[after] - stamps[after - 1] < 50_000_000
        for message in nodes.setpoints[after - 1:after + 1]:
            point = message.points[0]
            assert not any(point.velocities) and not any(point.accelerations), message


class Cli:
    """`vibration-shaping tune` as a user runs it: the installed executable, its own process."""

    def __init__(self, monkeypatch, tmp_path, nodes, *args):
        executable, env = installed_executable(monkeypatch, 'vibration-shaping')
        self.log = open(tmp_path / f'tune_{time.monotonic_ns()}.txt', 'w+')
        self.process = subprocess.Popen(
            [executable, 'tune', '--generator', nodes.generator, '--response-topic',
             f'{nodes.namespace}/flexible_axis_sim/deflection', *args],
            env=env, stdout=self.log, stderr=subprocess.STDOUT, cwd=tmp_path,
            start_new_session=True)

    def output(self):
        self.log.seek(0)
        return self.log.read()

    def wait_for_output(self, text, timeout):
        assert wait_for(lambda: text in self.output() or self.process.poll() is not None,
                        timeout), self.output()
        assert text in self.output(), self.output()

    def finish(self, timeout=60.0):
        try:
            status = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            pytest.fail(f'tune did not finish:\n{self.output()}')
        text = self.output()
        self.log.close()
        assert 'Traceback' not in text, text
        return status, text


FAST = ('--joints', 'elbow', '--band', '3:50', '--window', '1.0', '--excitations', '1')
"""A short cycle on the elbow (7.6 Hz, z 0.06: its free decay dies out within a second)."""


def interrupt_while_moving(cli, nodes, text, wait_s, move_s):
    """Once `cli` printed `text`, send SIGINT while the elbow moves; return cli.finish()."""
    cli.wait_for_output(text, wait_s)
    moving = len(nodes.setpoints)
    assert nodes.spin_until(lambda: any(m.points[0].velocities[2] != 0.0
                                        for m in nodes.setpoints[moving:]), move_s)
    cli.process.send_signal(signal.SIGINT)
    return cli.finish()


def test_refusals_and_ctrl_c_leave_the_generator_as_it_was(
        nodes, rclpy_context, monkeypatch, tmp_path):
    original = nodes.modes('elbow')
    # a band without the mode: the identification is refused and nothing is applied
    with open(tmp_path / 'refused.txt', 'w+') as out:
        with pytest.raises(TuneError, match='identification refused, nothing applied: elbow: '
                                            'no decaying mode'):
            tune(TuneOptions(joints=('elbow',), generator=nodes.generator,
                             response=f'{nodes.namespace}/flexible_axis_sim/deflection',
                             band=(20.0, 100.0), window_s=0.5, excitations=1), out,
                 context=rclpy_context)
    assert nodes.modes('elbow') == original and not nodes.events
    # Ctrl-C during the excitation: nothing was changed, nothing is
    status, text = interrupt_while_moving(Cli(monkeypatch, tmp_path, nodes, *FAST), nodes,
                                          'before:', 30.0, 10.0)
    assert status == 1 and 'interrupted (Ctrl-C): the parameters are unchanged' in text, text
    assert 'excitation 1/1' not in text, text  # it was stopped during the excitation
    assert nodes.modes('elbow') == original and not nodes.events
    # Ctrl-C during the verification move: the old modes come back once the joint rests
    status, text = interrupt_while_moving(Cli(monkeypatch, tmp_path, nodes, *FAST), nodes,
                                          'applied with set_parameters_atomically', 60.0, 20.0)
    assert status == 1 and 'interrupted (Ctrl-C): the old parameters are back' in text, text
    assert nodes.spin_until(lambda: len(nodes.events) == 2, 5.0), nodes.events
    assert nodes.modes('elbow') == original
    check_changes_at_rest(nodes)
    # a joint whose modes follow a frequency schedule is refused before anything moves
    from rclpy.parameter import Parameter

    future = nodes.parameters.set_parameters_atomically([
        Parameter('joints.elbow.frequency_scale_positions', value=[0.0, 1.0]),
        Parameter('joints.elbow.frequency_scale_factors', value=[1.0, 0.9])])
    assert nodes.spin_until(future.done, 10.0) and future.result().result.successful
    count = len(nodes.setpoints)
    with open(tmp_path / 'scheduled.txt', 'w+') as out:
        with pytest.raises(TuneError, match='elbow: the modes follow a frequency schedule'):
            tune(TuneOptions(joints=('elbow',), generator=nodes.generator,
                             response=f'{nodes.namespace}/flexible_axis_sim/deflection',
                             window_s=0.5, excitations=1), out, context=rclpy_context)
    assert all(not any(m.points[0].velocities) for m in nodes.setpoints[count:])


def test_bad_command_lines_are_refused(capsys):
    for argv, message in (
            (['tune'], '--joints'),
            (['tune', '--joints', 'elbow', '--window', '1.0'], 'shorter than 2 periods'),
            (['tune', '--joints', 'elbow', '--band', '5'], 'FMIN'),
            (['tune', '--joints', 'elbow', '--band', '50:5'], 'FMIN'),
            (['tune', '--joints', 'elbow,elbow'], 'twice'),
            (['tune', '--joints', 'elbow', '--excitations', '0'], '--excitations'),
            (['tune', '--joints', 'elbow', '--amplitude', '-1'], '--amplitude')):
        assert cli_main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv


def test_a_session_of_the_caller_must_match_the_options():
    class Other:  # a Session of another generator, without the setpoint stream
        generator, response, streams_setpoints = '/other', '/flexible_axis_sim/deflection', True

    class Blind:
        generator, response, streams_setpoints = '/trajectory_generator', \
            '/flexible_axis_sim/deflection', False

    for session in (Other(), Blind()):
        with pytest.raises(ValueError, match='setpoints of options.generator'):
            tune(TuneOptions(joints=('elbow',)), None, session=session)


def test_session_reads_parameters_when_some_are_unset(rclpy_context):
    """The get_parameters service answers nothing if one name is unset: the session asks right."""
    from rclpy.parameter import Parameter
    from vibration_shaping_ros.tools.live import Session

    node = Node('unset_parameters', context=rclpy_context, namespace=f'/vsr_unset_{os.getpid()}')
    node.declare_parameter('count', 3)
    node.declare_parameter('cpus', [1, 2])
    node.declare_parameter('unset', Parameter.Type.DOUBLE)
    spinner = SpinThread(rclpy_context, node)
    session = Session(rclpy_context, generator=node.get_fully_qualified_name())
    try:
        assert session.parameters.wait_for_services(timeout_sec=10.0)
        assert session.get_parameters(['count', 'unset', 'cpus']) == {
            'count': 3, 'unset': None, 'cpus': [1, 2]}
    finally:
        session.close()
        spinner.close()
