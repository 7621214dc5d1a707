"""
The package's demonstration: both nodes, one move per profile, the vibration they leave.

    bash scripts/demo.sh [--quick] [--output-dir DIR] [--params-file FILE] [--domain-id N]

What it does, entirely through ROS:
  1. starts flexible_axis_sim and trajectory_generator as two processes, exactly as
     `ros2 run vibration_shaping_ros <exe> --ros-args --params-file FILE` would (the executable
     is found through ament_index: <package prefix>/lib/vibration_shaping_ros/<exe>), on a
     ROS_DOMAIN_ID of its own; FILE defaults to the installed config/small_arm.yaml, whose
     simulated plant is a few percent off the model the generator plans with;
  2. for each profile (ruckig, damped_jerk, jerk_limited, ruckig+zvd, then auto if the
     generator accepts it), sets the generator's profile and shaper through its
     set_parameters_atomically service (refused: the profile is skipped and the reason
     printed), sends one goal for every joint on /trajectory_generator/goal (alternately
     there and back: the plant is linear, the direction does not matter), and records
     /flexible_axis_sim/deflection;
  3. prints per profile the move duration (the generator's diagnostics), the residual
     vibration (peak |deflection| of any joint after its motion ended) and the settle time
     (from the goal until the move ended and every |deflection| stays below the tolerance,
     1e-4 in the joints' unit: 0.1 mm on a linear axis, 0.1 mrad on these revolute joints);
  4. writes the deflection of every joint over time, one panel per profile, to
     <output-dir>/deflection.png (default demo_output/, which ignores itself in git);
  5. tune (tune_step): gives the simulator a plant 13 to 17 % off the generator's model for
     shoulder_lift (two modes) and elbow (TUNE_PLANT, through its set_parameters_atomically),
     runs one `vibration-shaping tune` cycle on them (tools/tune.py) with the YAML's
     damped_jerk+zv, and prints the identified modes against the true ones and the
     verification move's settle time against the one planned with the exact plant model;
     the before and after moves go to <output-dir>/tune.png;
  6. records its whole run to <output-dir>/demo.mcap (RECORDED: the goals, the setpoint
     stream, the planned trajectories, the deflection, the actuator states and the load
     acceleration) as the serialized messages it receives (tools/recording.py McapRecorder: a
     file Foxglove, PlotJuggler and `ros2 bag info` open, and `vibration-shaping identify`
     reads), and prints how many messages each topic got;
  7. stops both nodes with SIGINT and checks that they exit cleanly (status 0).

"Settled" is judged on what was recorded: |deflection| below the tolerance for QUIET_S
(more than two periods of the slowest mode) after the move; a profile that does not settle
within the time allowed is reported as "> N s". --quick: two profiles, short waits, a short
tune of the elbow alone (a smoke test). Exit status: 0 when everything ran, 1 otherwise.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence

from .executables import find_executable, PACKAGE
from .live import measure, NodeError, Run, Session, TOLERANCE, wait_still

EXECUTABLES = ('flexible_axis_sim', 'trajectory_generator')
STILL = TOLERANCE / 10  # the plant counts as still below this: a new move may start
PROFILES = (('ruckig', 'ruckig', 'none'), ('damped_jerk', 'damped_jerk', 'none'),
            ('jerk_limited', 'jerk_limited', 'none'), ('ruckig+zvd', 'ruckig', 'zvd'),
            ('auto', 'auto', 'none'))
QUICK_PROFILES = (PROFILES[3], PROFILES[0])  # the one that settles first: no carry-over
GOAL = (0.6, 0.5, 0.8, 1.0)  # one target per joint, in joint_names order (more: 0.5)
#: The tune step's plant: modes 13 to 17 % off the generator's model (2.5, 9.8 Hz; 6.5 Hz in
#: config/small_arm.yaml), damping higher, as (frequency Hz, damping ratio) per mode.
TUNE_PLANT = {'shoulder_lift': ((2.15, 0.03), (8.5, 0.07)), 'elbow': ((7.6, 0.06),)}
QUICK_TUNE_JOINTS = ('elbow',)  # its vibration dies out within a second
TUNE_NOISE = 1e-6  # rad: the deflection's measurement noise in the tune step (an encoder's)
TUNE_METHOD = ('damped_jerk', 'zv')  # config/small_arm.yaml's
RECORDED = (('/trajectory_generator/goal', 'sensor_msgs/msg/JointState'),
            ('/trajectory_generator/excitation_goal', 'sensor_msgs/msg/JointState'),
            ('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory'),
            ('/trajectory_generator/planned_trajectory', 'trajectory_msgs/msg/JointTrajectory'),
            ('/flexible_axis_sim/deflection', 'sensor_msgs/msg/JointState'),
            ('/joint_states', 'sensor_msgs/msg/JointState'),
            ('/flexible_axis_sim/load_acceleration', 'sensor_msgs/msg/JointState'))
"""Topics written to demo.mcap."""


class DemoError(RuntimeError):
    """Something the demo cannot go on without; the message says what."""


# ---------------------------------------------------------------------------------------------
# finding and starting the nodes


def executable(name: str) -> str:
    """Return the path of `name` as `ros2 run vibration_shaping_ros NAME` resolves it."""
    try:
        return find_executable(name, PACKAGE)
    except LookupError as error:
        raise DemoError(f'{error}; or use scripts/demo.sh') from None


def default_params_file() -> str:
    """Return the installed config/small_arm.yaml."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(PACKAGE), 'config', 'small_arm.yaml')


class NodeProcess:
    """One node started as `ros2 run` starts it; its output goes to a log file."""

    def __init__(self, name: str, args: Sequence[str], env: Dict[str, str], log: Path) -> None:
        self.name = name
        self.log = log
        self._log = open(log, 'w')
        self.process = subprocess.Popen([executable(name), *args], env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT)

    def alive(self) -> bool:
        """Return whether the process still runs."""
        return self.process.poll() is None

    def output(self) -> str:
        """Return what the node printed so far."""
        self._log.flush()
        return self.log.read_text(errors='replace')

    def stop(self, timeout: float = 15.0) -> Optional[int]:
        """Stop with SIGINT (Ctrl-C); return the exit status (None if it had to be killed)."""
        status = self.process.poll()
        if status is None:
            self.process.send_signal(signal.SIGINT)
            try:
                status = self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
                status = None
        self._log.close()
        return status


# ---------------------------------------------------------------------------------------------
# recording


def record(node, path: Path):
    """Subscribe `node` to RECORDED as raw bytes written to `path`; return the McapRecorder."""
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from vibration_shaping_ros.nodes.trajectory_generator import PLANNED_TRAJECTORY_QOS
    from .recording import McapRecorder, offered_qos_yaml

    recorder = McapRecorder(path)
    classes = {'sensor_msgs/msg/JointState': JointState,
               'trajectory_msgs/msg/JointTrajectory': JointTrajectory}
    channels: Dict[str, int] = {}
    clock = node.get_clock()

    def writer(topic: str, msgtype: str):
        def write(data: bytes) -> None:
            channel = channels.get(topic)
            if channel is None:  # the first message: its publishers are known by now
                offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]
                channel = channels[topic] = recorder.add_topic(topic, msgtype,
                                                               offered_qos_yaml(offered))
            recorder.write(channel, clock.now().nanoseconds, data)
        return write

    for topic, msgtype in RECORDED:
        qos = PLANNED_TRAJECTORY_QOS if topic.endswith('planned_trajectory') else 2000
        node.create_subscription(classes[msgtype], topic, writer(topic, msgtype), qos, raw=True)
    return recorder


# ---------------------------------------------------------------------------------------------
# the tune step


def tune_step(demo: Session, processes: Sequence[NodeProcess], output: Path,
              quick: bool) -> int:
    """
    Give the simulator a plant far off the model, tune it (tools/tune.py); return a status.

    Prints the tune's own output, then the identified modes against the true ones and the
    verification move's settle time against the one planned with the exact plant model (the
    core's settle_time of the same move, planned with the true modes, on the true plant).
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from ..core.flexible_axis import FlexibleAxis
    from ..core.limits import Mode
    from ..core.methods import MotionPlanner
    from ..core.metrics import settle_time
    from ..nodes.parameters import joint_parameter
    from .tune import tune, TuneError, TuneOptions

    plant = {joint: tuple(Mode(*mode) for mode in modes) for joint, modes in TUNE_PLANT.items()
             if not quick or joint in QUICK_TUNE_JOINTS}
    print(f'\ndemo: tune: the simulated plant of {", ".join(plant)} is now far off the '
          "generator's model: " + '; '.join(
              f'{joint} ' + ', '.join(f'{m.frequency_hz:g} Hz z {m.damping:g}' for m in modes)
              for joint, modes in plant.items())
          + f'; measurement noise {TUNE_NOISE:g} rad', flush=True)
    refused = demo.set_method(*TUNE_METHOD)
    if refused:
        raise DemoError(f'tune: trajectory_generator refused {"+".join(TUNE_METHOD)} ({refused})')
    wait_still(demo, STILL, 20.0, processes)  # the simulator restarts a changed plant at rest
    simulator = AsyncParameterClient(demo.node, 'flexible_axis_sim')
    result = demo.call(simulator.set_parameters_atomically([
        parameter for joint, modes in plant.items() for parameter in (
            Parameter(joint_parameter(joint, 'frequencies_hz'),
                      value=[m.frequency_hz for m in modes]),
            Parameter(joint_parameter(joint, 'damping_ratios'),
                      value=[m.damping for m in modes]))]
        + [Parameter('measurement_noise', value=TUNE_NOISE)]),
        "the simulator's parameters").result
    if not result.successful:
        raise DemoError(f'tune: flexible_axis_sim refused the plant ({result.reason})')
    began = (demo.samples[-1][0] - demo.samples[0][0]) / 1e9
    print(f'demo: tune: the new plant is simulated from {math.floor(10.0 * began) / 10.0:.1f} s '
          "after the recording's first deflection sample on (what `vibration-shaping identify"
          ' --from` counts from)', flush=True)
    options = TuneOptions(joints=tuple(plant))
    if quick:
        options = TuneOptions(joints=tuple(plant), band=(3.0, 50.0), window_s=1.0,
                              excitations=2)
    command = f'vibration-shaping tune --joints {",".join(plant)}' + (
        ' --band 3:50 --window 1 --excitations 2' if quick else '')
    print(f'demo: tune: $ {command}', flush=True)
    try:
        tuned = tune(options, sys.stdout, session=demo)
    except TuneError as error:
        print(f'demo: tune: {error}', file=sys.stderr)
        return 1
    print(f'{"joint":<16}{"true f (Hz)":>12}{"z":>8}{"identified f":>14}{"z":>9}'
          f'{"error f":>10}{"error z":>10}')
    for joint, modes in plant.items():
        for true, found in zip(modes, tuned.identified[joint].modes):
            print(f'{joint:<16}{true.frequency_hz:>12.4f}{true.damping:>8.4f}'
                  f'{found.frequency_hz:>14.4f}{found.damping:>9.4f}'
                  f'{100 * (found.frequency_hz / true.frequency_hz - 1):>+8.3f} %'
                  f'{100 * (found.damping / true.damping - 1):>+8.2f} %')
    for joint, modes in plant.items():
        planner = MotionPlanner(TUNE_METHOD[0], tuned.config.joint(joint).limits, modes,
                                TUNE_METHOD[1])
        exact = settle_time(FlexibleAxis.from_modes(modes),
                            planner.plan(*tuned.moves['after'][joint]), TOLERANCE)
        measured = tuned.after.settles[joint]
        print(f'demo: tune: {joint}: settle {tuned.before.settles[joint]:.3f} s before, '
              f'{measured:.3f} s after; planned with the exact plant model {exact:.3f} s '
              f'({100 * (measured / exact - 1):+.1f} %)')
    png = output / 'tune.png'
    plot([tuned.before, tuned.after], demo.names, png)
    print(f'demo: tune: plot written to {png}')
    return 0


# ---------------------------------------------------------------------------------------------
# output


def table(runs: Sequence[Run]) -> str:
    """Return the per-profile summary as text."""
    lines = [f'{"profile":<14}{"move (s)":>10}{"residual (mrad)":>17}{"settle (s)":>12}  '
             'worst joint',
             '-' * 68]
    for run in runs:
        if run.skipped:
            lines.append(f'{run.label:<14}  skipped (the generator refused it: see above)')
            continue
        settle = f'{run.settle_s:.3f}' if run.settled else f'> {run.settle_s:.1f}'
        lines.append(f'{run.label:<14}{run.duration_s:>10.3f}{run.residual * 1e3:>17.4f}'
                     f'{settle:>12}  {run.residual_joint}')
    return '\n'.join(lines)


def plot(runs: Sequence[Run], names: Sequence[str], path: Path) -> None:
    """Write the deflection of every joint over time, one panel per profile, as a PNG."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    shown = [run for run in runs if not run.skipped and run.times]
    figure, axes = pyplot.subplots(len(shown), 1, figsize=(10, 2.3 * len(shown) + 0.8),
                                   sharex=True, squeeze=False)
    span = max(run.times[-1] for run in shown)
    for ax, run in zip(axes[:, 0], shown):
        for j, name in enumerate(names):
            ax.plot(run.times, [values[j] * 1e3 for values in run.deflections], lw=0.9,
                    label=name)
        ax.axhspan(-TOLERANCE * 1e3, TOLERANCE * 1e3, color='0.85', zorder=0)
        ax.axvline(run.duration_s, color='k', ls='--', lw=0.8)
        if run.settled:
            ax.axvline(run.settle_s, color='tab:red', ls=':', lw=1.0)
        settle = f'{run.settle_s:.2f} s' if run.settled else f'> {run.settle_s:.1f} s'
        ax.set_title(f'{run.label}: move {run.duration_s:.2f} s, residual '
                     f'{run.residual * 1e3:.3f} mrad, settle {settle}', fontsize=9)
        ax.set_yscale('symlog', linthresh=TOLERANCE * 1e3, linscale=0.6)
        ax.set_ylabel('deflection (mrad)')
        ax.grid(alpha=0.3)
        ax.set_xlim(-0.1, span)
    axes[0, 0].legend(loc='upper right', fontsize=8, ncol=len(names))
    axes[-1, 0].set_xlabel('time since the goal (s).  dashed: the move ends; dotted: settled; '
                           f'grey: the tolerance +-{TOLERANCE * 1e3:g} mrad (symlog y axis)')
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


# ---------------------------------------------------------------------------------------------
# main


def parse_args(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--quick', action='store_true',
                        help='two profiles and short waits (a smoke test)')
    parser.add_argument('--output-dir', default='demo_output', type=Path,
                        help='where deflection.png, demo.mcap and the node logs go (default '
                             'demo_output)')
    parser.add_argument('--params-file', default=None,
                        help='parameter file of both nodes (default: the installed '
                             'config/small_arm.yaml)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID of the demo (default: one derived from the pid)')
    return parser.parse_args(argv)


def _prepare_output(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    ignore = directory / '.gitignore'
    if not ignore.exists():
        ignore.write_text('# written by vibration_shaping_ros.tools.demo\n*\n')


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo; return the exit status."""
    args = parse_args(argv)
    started = time.monotonic()
    domain = args.domain_id if args.domain_id is not None else 60 + os.getpid() % 40
    output = args.output_dir
    _prepare_output(output)
    profiles = QUICK_PROFILES if args.quick else PROFILES
    max_settle = 3.0 if args.quick else 20.0
    goal = tuple(0.5 * g for g in GOAL) if args.quick else GOAL

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({key: env[key] for key in ('ROS_DOMAIN_ID', 'OPENBLAS_NUM_THREADS',
                                                 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    processes: List[NodeProcess] = []
    runs: List[Run] = []
    status = 0
    demo = None
    recorder = None
    context = None
    try:
        params = args.params_file or default_params_file()
        first_profile, first_shaper = profiles[0][1], profiles[0][2]
        print(f'demo: ROS_DOMAIN_ID={domain}, parameters {params}', flush=True)
        processes.append(NodeProcess('flexible_axis_sim', ['--ros-args', '--params-file', params],
                                     env, output / 'flexible_axis_sim.log'))
        processes.append(NodeProcess('trajectory_generator', [
            '--ros-args', '--params-file', params,
            '-p', f'trajectory_generator:profile:={first_profile}',
            '-p', f'trajectory_generator:shaper:={first_shaper}'],
            env, output / 'trajectory_generator.log'))

        import rclpy
        from rclpy.signals import SignalHandlerOptions

        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        demo = Session(context, setpoints=True)  # the tune step runs on it
        recorder = record(demo.node, output / 'demo.mcap')
        ready = demo.spin_until(
            lambda: (len(demo.samples) > 200 and demo.goal_pub.get_subscription_count() > 0
                     and demo.parameters.services_are_ready() and demo.diagnostics),
            60.0, processes)
        if not ready:
            raise DemoError('the nodes did not come up within 60 s:\n'
                            + '\n'.join(p.output() for p in processes))
        names = demo.names
        print(f'demo: {len(names)} joints {", ".join(names)}; nodes up after '
              f'{time.monotonic() - started:.1f} s', flush=True)
        target = list(goal) + [0.5] * max(0, len(names) - len(goal))
        target = target[:len(names)]
        home = [0.0] * len(names)
        there = False
        for label, profile, shaper in profiles:
            run = Run(label)
            runs.append(run)
            refused = demo.set_method(profile, shaper)
            if refused:
                run.skipped = f'trajectory_generator refused it ({refused})'
                print(f'demo: {label}: skipped, {run.skipped}', flush=True)
                continue
            # the previous move's vibration must have died out, or it would count against this one
            if not wait_still(demo, STILL, 2.0 if args.quick else 10.0, processes):
                print(f'demo: {label}: the plant still vibrates above {STILL:g}: it adds to '
                      'this move', flush=True)
            measure(demo, run, home if there else target, processes, max_settle)
            there = not there
            settle = f'{run.settle_s:.2f} s' if run.settled else (
                f'> {run.settle_s:.1f} s (not settled: the next move starts with this '
                'vibration)')
            print(f'demo: {label}: move {run.duration_s:.3f} s, residual '
                  f'{run.residual * 1e3:.4f} mrad ({run.residual_joint}), settle {settle}',
                  flush=True)
        print()
        print(f'Residual vibration and settle time (tolerance {TOLERANCE:g} rad = '
              f'{TOLERANCE * 1e3:g} mrad; measured through ROS from the goal time)')
        print(table(runs))
        print()
        png = output / 'deflection.png'
        plot(runs, names, png)
        print(f'demo: plot written to {png}')
        status = tune_step(demo, processes, output, args.quick) or status
    except (DemoError, NodeError) as error:
        print(f'demo: {error}', file=sys.stderr)
        status = 1
    except KeyboardInterrupt:
        print('demo: interrupted', file=sys.stderr)
        status = 1
    finally:
        if demo is not None:
            demo.close()
        if recorder is not None:
            recorder.close()
            counts = recorder.counts
            print(f'demo: recorded {sum(counts.values())} messages to {recorder.path}: '
                  + ', '.join(f'{topic} {counts.get(topic, 0)}' for topic, _ in RECORDED))
        if context is not None:
            rclpy.try_shutdown(context=context)
        for process in reversed(processes):
            code = process.stop()
            if code == 0:
                print(f'demo: {process.name} stopped cleanly (SIGINT, exit 0)')
            else:
                print(f'demo: {process.name} did not stop cleanly (exit {code}); log: '
                      f'{process.log}', file=sys.stderr)
                status = 1
            if 'Traceback' in process.log.read_text(errors='replace'):
                print(f'demo: {process.name} printed a traceback; log: {process.log}',
                      file=sys.stderr)
                status = 1
    print(f'demo: finished in {time.monotonic() - started:.1f} s with status {status}')
    return status


if __name__ == '__main__':
    sys.exit(main())
