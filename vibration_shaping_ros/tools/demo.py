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
     vibration (peak |deflection| of any joint after the move ended) and the settle time
     (from the goal until the move ended and every |deflection| stays below the tolerance,
     1e-4 in the joints' unit: 0.1 mm on a linear axis, 0.1 mrad on these revolute joints);
  4. writes the deflection of every joint over time, one panel per profile, to
     <output-dir>/deflection.png (default demo_output/, which ignores itself in git);
  5. records its whole run to <output-dir>/demo.mcap (RECORDED: the goals, the setpoint
     stream, the planned trajectories, the deflection, the actuator states and the load
     acceleration) as the serialized messages it receives (tools/recording.py McapRecorder: a
     file Foxglove, PlotJuggler and `ros2 bag info` open, and `vibration-shaping identify`
     reads), and prints how many messages each topic got;
  6. stops both nodes with SIGINT and checks that they exit cleanly (status 0).

"Settled" is judged on what was recorded: |deflection| below the tolerance for QUIET_S
(more than two periods of the slowest mode) after the move; a profile that does not settle
within the time allowed is reported as "> N s". --quick: two profiles, short waits (a smoke
test). Exit status: 0 when everything ran, 1 otherwise.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

from .executables import find_executable, PACKAGE

EXECUTABLES = ('flexible_axis_sim', 'trajectory_generator')
TOLERANCE = 1e-4
QUIET_S = 1.0
STILL = TOLERANCE / 10  # the plant counts as still below this: a new move may start
PROFILES = (('ruckig', 'ruckig', 'none'), ('damped_jerk', 'damped_jerk', 'none'),
            ('jerk_limited', 'jerk_limited', 'none'), ('ruckig+zvd', 'ruckig', 'zvd'),
            ('auto', 'auto', 'none'))
QUICK_PROFILES = (PROFILES[3], PROFILES[0])  # the one that settles first: no carry-over
GOAL = (0.6, 0.5, 0.8, 1.0)  # one target per joint, in joint_names order (more: 0.5)
_NS = 1_000_000_000
RECORDED = (('/trajectory_generator/goal', 'sensor_msgs/msg/JointState'),
            ('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory'),
            ('/trajectory_generator/planned_trajectory', 'trajectory_msgs/msg/JointTrajectory'),
            ('/flexible_axis_sim/deflection', 'sensor_msgs/msg/JointState'),
            ('/joint_states', 'sensor_msgs/msg/JointState'),
            ('/flexible_axis_sim/load_acceleration', 'sensor_msgs/msg/JointState'))
"""Topics written to demo.mcap."""


class DemoError(RuntimeError):
    """Something the demo cannot go on without; the message says what."""


@dataclass
class Run:
    """One profile's move as recorded through ROS (times in s since the goal was accepted)."""

    label: str
    goal_ns: int = 0
    duration_s: float = math.nan
    skipped: Optional[str] = None
    times: List[float] = field(default_factory=list)
    deflections: List[Sequence[float]] = field(default_factory=list)
    residual: float = math.nan
    residual_joint: str = ''
    settle_s: float = math.nan
    settled: bool = False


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
# talking to the nodes


class Demo:
    """The demo's own ROS node: goals out, deflection, plans and diagnostics in."""

    def __init__(self, context, recording: Optional[Path] = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from vibration_shaping_ros.nodes.runtime import make_executor
        from vibration_shaping_ros.nodes.trajectory_generator import PLANNED_TRAJECTORY_QOS

        self.context = context
        self.node = Node('vibration_shaping_demo', context=context)
        self.names: List[str] = []
        self.samples: List[Tuple[int, Tuple[float, ...]]] = []
        self.plans: List[JointTrajectory] = []
        self.diagnostics: Dict[str, str] = {}
        self._joint_state = JointState
        self.node.create_subscription(JointState, '/flexible_axis_sim/deflection',
                                      self._on_deflection, 2000)
        self.node.create_subscription(JointTrajectory, '/trajectory_generator/planned_trajectory',
                                      self.plans.append, PLANNED_TRAJECTORY_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.goal_pub = self.node.create_publisher(JointState, '/trajectory_generator/goal', 10)
        self.parameters = AsyncParameterClient(self.node, 'trajectory_generator')
        self.recorder = None
        if recording is not None:
            self._record(recording, PLANNED_TRAJECTORY_QOS)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)

    def _record(self, path: Path, planned_qos) -> None:
        """Subscribe to RECORDED as raw bytes and write them to `path` (McapRecorder)."""
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from .recording import McapRecorder, offered_qos_yaml

        self.recorder = McapRecorder(path)
        classes = {'sensor_msgs/msg/JointState': JointState,
                   'trajectory_msgs/msg/JointTrajectory': JointTrajectory}
        channels: Dict[str, int] = {}
        clock = self.node.get_clock()

        def writer(topic: str, msgtype: str):
            def write(data: bytes) -> None:
                channel = channels.get(topic)
                if channel is None:  # the first message: its publishers are known by now
                    offered = [info.qos_profile for info in
                               self.node.get_publishers_info_by_topic(topic)]
                    channel = channels[topic] = self.recorder.add_topic(
                        topic, msgtype, offered_qos_yaml(offered))
                self.recorder.write(channel, clock.now().nanoseconds, data)
            return write

        for topic, msgtype in RECORDED:
            qos = planned_qos if topic.endswith('planned_trajectory') else 2000
            self.node.create_subscription(classes[msgtype], topic, writer(topic, msgtype), qos,
                                          raw=True)

    def _on_deflection(self, message) -> None:
        if not self.names:
            self.names = list(message.name)
        stamp = message.header.stamp.sec * _NS + message.header.stamp.nanosec
        self.samples.append((stamp, tuple(message.position)))

    def _on_diagnostics(self, message) -> None:
        for status in message.status:
            if status.name.startswith('trajectory_generator'):
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def spin_until(self, predicate, timeout: float, processes: Sequence[NodeProcess] = ()):
        """Spin until `predicate()` holds (True) or `timeout` s pass (False)."""
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            for process in processes:
                if not process.alive():
                    raise DemoError(f'{process.name} exited early:\n{process.output()}')
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)

    def set_method(self, profile: str, shaper: str, timeout: float = 10.0) -> Optional[str]:
        """Set the generator's profile and shaper; return the refusal reason, None if done."""
        from rclpy.parameter import Parameter

        future = self.parameters.set_parameters_atomically(
            [Parameter('profile', value=profile), Parameter('shaper', value=shaper)])
        if not self.spin_until(future.done, timeout):
            raise DemoError('trajectory_generator did not answer set_parameters_atomically')
        result = future.result().result
        return None if result.successful else (result.reason or 'refused')

    def send_goal(self, positions: Sequence[float]) -> None:
        """Publish one goal for every joint."""
        self.goal_pub.publish(self._joint_state(name=list(self.names),
                                                position=[float(p) for p in positions]))

    def close(self) -> None:
        """Destroy the node and its executor; finish the recording."""
        self.executor.shutdown()
        self.node.destroy_node()
        if self.recorder is not None:
            self.recorder.close()


# ---------------------------------------------------------------------------------------------
# one profile


def wait_still(demo: Demo, level: float, timeout: float,
               processes: Sequence[NodeProcess]) -> bool:
    """Wait until every |deflection| stayed below `level` for QUIET_S / 2 (or `timeout` s)."""
    window = int(QUIET_S / 2 * _NS)

    def still() -> bool:
        samples = demo.samples
        if not samples or samples[-1][0] - samples[0][0] < window:
            return False
        newest = samples[-1][0]
        for stamp, values in reversed(samples):
            if newest - stamp > window:
                return True
            if max(abs(v) for v in values) > level:
                return False
        return False

    return demo.spin_until(still, timeout, processes)


def measure(demo: Demo, run: Run, target: Sequence[float], processes: Sequence[NodeProcess],
            max_settle_s: float) -> None:
    """Move to `target` with the current method and fill `run` from what ROS delivers."""
    plans_before = len(demo.plans)
    accepted_before = int(demo.diagnostics.get('goals_accepted', '0') or 0)
    demo.send_goal(target)
    if not demo.spin_until(lambda: len(demo.plans) > plans_before
                           and int(demo.diagnostics.get('goals_accepted', '0') or 0)
                           > accepted_before, 10.0, processes):
        raise DemoError(f'{run.label}: the goal was not accepted ({demo.diagnostics})')
    plan = demo.plans[-1]
    run.goal_ns = plan.header.stamp.sec * _NS + plan.header.stamp.nanosec
    duration = demo.diagnostics.get('planned_duration_s')
    if duration:
        run.duration_s = float(duration)
    else:  # the last point of the plan: the first sample at or after the end
        last = plan.points[-1].time_from_start
        run.duration_s = last.sec + last.nanosec * 1e-9
    end_ns = run.goal_ns + int(run.duration_s * _NS)
    first = next((i for i in range(len(demo.samples) - 1, -1, -1)
                  if demo.samples[i][0] < run.goal_ns - _NS // 10), -1) + 1
    state = {'last_above': None}

    def settled() -> bool:
        samples = demo.samples
        for stamp, values in samples[state.setdefault('scanned', first):]:
            if max(abs(v) for v in values) > TOLERANCE:
                state['last_above'] = stamp
        state['scanned'] = len(samples)
        if not samples or samples[-1][0] < end_ns:
            return False
        since = max(end_ns, state['last_above'] or end_ns)
        return samples[-1][0] - since >= QUIET_S * _NS

    run.settled = demo.spin_until(settled, run.duration_s + max_settle_s + QUIET_S + 5.0,
                                  processes)
    samples = demo.samples[first:]
    run.times = [(stamp - run.goal_ns) / _NS for stamp, _ in samples]
    run.deflections = [values for _, values in samples]
    after = [(values, stamp) for stamp, values in samples if stamp > end_ns]
    if after:
        peaks = [max(abs(values[j]) for values, _ in after) for j in range(len(demo.names))]
        worst = max(range(len(peaks)), key=peaks.__getitem__)
        run.residual, run.residual_joint = peaks[worst], demo.names[worst]
    last_above = state['last_above']
    settle_ns = max(end_ns, last_above if last_above is not None else end_ns)
    run.settle_s = (settle_ns - run.goal_ns) / _NS if run.settled else \
        (samples[-1][0] - run.goal_ns) / _NS if samples else math.nan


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
        demo = Demo(context, output / 'demo.mcap')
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
    except DemoError as error:
        print(f'demo: {error}', file=sys.stderr)
        status = 1
    except KeyboardInterrupt:
        print('demo: interrupted', file=sys.stderr)
        status = 1
    finally:
        if demo is not None:
            demo.close()
            counts = demo.recorder.counts
            print(f'demo: recorded {sum(counts.values())} messages to {demo.recorder.path}: '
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
