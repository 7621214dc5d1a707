"""
trajectory_generator: goals in, shaped setpoints out.

Topics (names relative to the node's namespace):
  ~/goal               sensor_msgs/JointState in: target positions (a subset of the joints)
  joint_trajectory     trajectory_msgs/JointTrajectory out: one point per tick at rate_hz,
                       the planned motion sampled at header.stamp (time_from_start 0)
  ~/planned_trajectory trajectory_msgs/JointTrajectory out (transient local, depth 1): the
                       whole motion of each accepted goal, sampled at rate_hz, for a
                       joint_trajectory_controller
  /diagnostics         diagnostic_msgs/DiagnosticArray out: ~1 Hz and on every goal

Each joint has its own core ShapedMotion. A goal for a joint at rest is planned with the
current parameters; a goal for a moving joint replans that motion from the current instant
(same filter chain, so the stream stays continuous and the cancelled modes stay cancelled);
new parameters therefore apply to a joint's next goal from rest.
"""
from __future__ import annotations

import math
import signal
import sys
import threading
from typing import Dict, List, Optional, Sequence, Tuple

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time as RosTime
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vibration_shaping_ros.nodes.parameters import (
    declare_generator_parameters,
    generator_config_from_node,
    generator_config_from_values,
    generator_parameter_names,
    GeneratorConfig,
    ParameterError,
    ParameterGuard,
)

NODE_NAME = 'trajectory_generator'
DIAGNOSTICS_PERIOD = 1.0  # s
REJECTION_LOG_THROTTLE = 1.0  # s
_ZERO = 1e-12  # |velocity| below which the final planned point is exactly at rest

PLANNED_TRAJECTORY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


class GoalRejected(ValueError):
    """A goal the node refuses; the message says why."""


def time_to_seconds(stamp: Time) -> float:
    """Convert a builtin_interfaces Time to float seconds, as the node reads its clock."""
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) * 1e-9


def seconds_to_duration(seconds: float) -> Duration:
    """Convert non-negative float seconds to a builtin_interfaces Duration (to the ns)."""
    nanoseconds = max(0, int(round(seconds * 1e9)))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def parse_goal(message: JointState, config: GeneratorConfig) -> Dict[str, float]:
    """Return the goal positions by joint name; raise GoalRejected with the reason."""
    names = list(message.name)
    positions = [float(p) for p in message.position]
    if not names:
        raise GoalRejected('empty goal: no joint names')
    if len(positions) != len(names):
        raise GoalRejected(f'{len(names)} joint names but {len(positions)} positions')
    duplicated = sorted({name for name in names if names.count(name) > 1})
    if duplicated:
        raise GoalRejected(f'duplicated joint name(s): {", ".join(duplicated)}')
    known = config.joint_names
    unknown = [name for name in names if name not in known]
    if unknown:
        raise GoalRejected(f'unknown joint(s): {", ".join(unknown)} (known: '
                           f'{", ".join(known)})')
    goal = {}
    for name, position in zip(names, positions):
        if not math.isfinite(position):
            raise GoalRejected(f'position of {name} is not finite ({position})')
        try:
            config.joint(name).limits.check_position(position)
        except ValueError as error:
            raise GoalRejected(f'{name}: {error}') from None
        goal[name] = position
    return goal


class TrajectoryGenerator(Node):
    """Plans shaped motions to the goals it receives and streams their setpoints."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            names = declare_generator_parameters(self)
            self._config = generator_config_from_node(self)
        except ParameterError:
            self.destroy_node()
            raise
        self._names: Tuple[str, ...] = tuple(names)
        self._generation = 0  # bumped on every accepted parameter change
        ParameterGuard(self, generator_parameter_names(names), generator_config_from_values,
                       self._apply_config)

        now = self._now()
        self._motions = {name: self._config.planners[name].hold(position, now)
                         for name, position in zip(self._names,
                                                   self._config.initial_positions)}
        self._motion_generation = {name: self._generation for name in self._names}
        self._reported_stale = -1

        self._goals_accepted = 0
        self._goals_rejected = 0
        self._last_rejection: Optional[str] = None
        self._last_goal_time: Optional[float] = None
        self._planned_duration = 0.0
        self._planned_end = now
        self._planned_generation = 0
        self._planned_lock = threading.Lock()

        self._setpoint_pub = self.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self._planned_pub = self.create_publisher(JointTrajectory, '~/planned_trajectory',
                                                  PLANNED_TRAJECTORY_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._goal_sub = self.create_subscription(JointState, '~/goal', self._on_goal, 10)
        self._timer = self.create_timer(1.0 / self._config.rate_hz, self._on_tick)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(f'{len(self._names)} joint(s) {", ".join(self._names)}: '
                               f'{self._config.describe()}')

    # ---- time and state ---------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @property
    def config(self) -> GeneratorConfig:
        """Return the configuration the next goal from rest is planned with."""
        return self._config

    @property
    def motions(self) -> Dict[str, object]:
        """Return the current core motion of each joint (a copy of the mapping)."""
        return dict(self._motions)

    def _moving(self, now: float) -> List[str]:
        return [name for name in self._names if now < self._motions[name].end_time]

    def sample(self, time: float) -> np.ndarray:
        """Sample every joint at `time`: position, velocity, acceleration, jerk (4, joints)."""
        states = np.zeros((4, len(self._names)))
        for column, name in enumerate(self._names):
            motion = self._motions[name]
            if time > motion.end_time:
                states[0, column] = motion.goal  # at rest (the core's contract); cheap
            else:
                states[:, column] = motion.evaluate(np.array([time]))[:, 0]
        return states

    # ---- parameters -------------------------------------------------------------------------

    def _apply_config(self, config: GeneratorConfig) -> None:
        self._config = config
        self._generation += 1
        moving = self._moving(self._now())
        text = config.describe()
        if moving:
            self.get_logger().info(f'new parameters ({text}) apply to the next goal from rest; '
                                   f'{", ".join(moving)} keep(s) the current motion')
        else:
            self.get_logger().info(f'new parameters: {text}')

    # ---- goals ------------------------------------------------------------------------------

    def _on_goal(self, message: JointState) -> None:
        stamp = self.get_clock().now()
        now = stamp.nanoseconds * 1e-9
        try:
            goal = parse_goal(message, self._config)
            motions, fresh = self._plan(goal, now)
        except GoalRejected as error:
            self._reject(str(error))
            return
        # A joint at rest can start when its plan is ready: no part of it is skipped by the
        # stream while the callback plans (a moving joint is replanned from `now` on).
        stamp = self.get_clock().now()
        delay = stamp.nanoseconds * 1e-9 - now
        motions.update({name: motions[name].delayed(delay) for name in fresh})
        self._motions.update(motions)
        now += delay  # from here on: the instant the new motions take effect
        self._goals_accepted += 1
        self._last_rejection = None
        self._last_goal_time = now
        self._planned_end = max(motion.end_time for motion in self._motions.values())
        self._planned_duration = max(0.0, self._planned_end - now)
        self.get_logger().info(
            'goal ' + ', '.join(f'{name}={position:.6g}' for name, position in goal.items())
            + f': {self._planned_duration:.3f} s')
        self._publish_diagnostics()
        self._planned_generation += 1
        threading.Thread(target=self._publish_planned, daemon=True,
                         args=(self._planned_generation, dict(self._motions), stamp)).start()

    def _publish_planned(self, generation: int, motions: Dict[str, object],
                         stamp: RosTime) -> None:
        """Build and publish ~/planned_trajectory off the executor (the stream goes on)."""
        message = self.planned_trajectory(stamp, motions)
        with self._planned_lock:
            if generation == self._planned_generation and self.context.ok():
                self._planned_pub.publish(message)

    def _plan(self, goal: Dict[str, float],
              now: float) -> Tuple[Dict[str, object], List[str]]:
        """
        Plan the joints of `goal`; return the new motions and the joints planned from rest.

        The caller commits the motions only if every joint planned.
        """
        motions = {}
        fresh = []
        stale = []
        for name, position in goal.items():
            motion = self._motions[name]
            try:
                if now >= motion.end_time:
                    motions[name] = self._config.planners[name].plan(motion.goal, position, now)
                    fresh.append(name)
                else:
                    motions[name] = motion.replanned(now, position)
                    if self._motion_generation[name] != self._generation:
                        stale.append(name)
            except (ValueError, RuntimeError) as error:
                raise GoalRejected(f'{name}: cannot plan to {position:.6g}: {error}') from None
        self._motion_generation.update({name: self._generation for name in fresh})
        if stale and self._reported_stale != self._generation:
            self._reported_stale = self._generation
            self.get_logger().info(f'{", ".join(stale)} replanned while moving: the new '
                                   'parameters apply to the next goal from rest')
        return motions, fresh

    def _reject(self, reason: str) -> None:
        self._goals_rejected += 1
        self._last_rejection = reason
        self.get_logger().warning(f'goal rejected: {reason}',
                                  throttle_duration_sec=REJECTION_LOG_THROTTLE)
        self._publish_diagnostics()

    # ---- output -----------------------------------------------------------------------------

    def _on_tick(self) -> None:
        stamp = self.get_clock().now()
        states = self.sample(stamp.nanoseconds * 1e-9)
        message = JointTrajectory()
        message.header.stamp = stamp.to_msg()
        message.joint_names = list(self._names)
        message.points = [JointTrajectoryPoint(
            positions=states[0].tolist(), velocities=states[1].tolist(),
            accelerations=states[2].tolist(), time_from_start=Duration())]
        self._setpoint_pub.publish(message)

    def planned_trajectory(self, stamp: RosTime,
                           motions: Optional[Dict[str, object]] = None) -> JointTrajectory:
        """
        Sample every joint's motion from `stamp` until all rest, at rate_hz.

        The first point is one period after `stamp` (header.stamp), the last one the first
        sample at or after the end of the motion, at rest: time_from_start strictly increases
        and the final velocity is zero, as a joint_trajectory_controller requires.
        """
        motions = self._motions if motions is None else motions
        start = stamp.nanoseconds * 1e-9
        period = 1.0 / self._config.rate_hz
        end = max(motion.end_time for motion in motions.values())
        count = max(1, math.ceil((end - start) / period - 1e-9))
        offsets = period * np.arange(1, count + 1)
        states = [motions[name].evaluate(start + offsets) for name in self._names]
        message = JointTrajectory()
        message.header.stamp = stamp.to_msg()
        message.joint_names = list(self._names)
        positions = np.array([s[0] for s in states]).T
        velocities = np.array([s[1] for s in states]).T
        accelerations = np.array([s[2] for s in states]).T
        velocities[-1][np.abs(velocities[-1]) < _ZERO] = 0.0
        accelerations[-1][np.abs(accelerations[-1]) < _ZERO] = 0.0
        message.points = [JointTrajectoryPoint(
            positions=positions[k].tolist(), velocities=velocities[k].tolist(),
            accelerations=accelerations[k].tolist(),
            time_from_start=seconds_to_duration(offsets[k])) for k in range(count)]
        return message

    def _publish_diagnostics(self) -> None:
        now = self._now()
        moving = self._moving(now)
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: motion'
        status.hardware_id = self.get_fully_qualified_name()
        if self._last_rejection is not None:
            status.level = DiagnosticStatus.WARN
            status.message = ('moving' if moving else 'idle') + '; last goal rejected'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'moving' if moving else 'idle'
        config = self._config
        values = [
            ('state', 'moving' if moving else 'idle'),
            ('moving_joints', ', '.join(moving)),
            ('profile', config.profile),
            ('shaper', config.shaper),
            ('rate_hz', f'{config.rate_hz:g}'),
            ('planned_duration_s', f'{self._planned_duration:.6f}'),
            ('remaining_s', f'{max(0.0, self._planned_end - now):.6f}'),
            ('goals_accepted', str(self._goals_accepted)),
            ('goals_rejected', str(self._goals_rejected)),
            ('last_goal_rejected', 'true' if self._last_rejection is not None else 'false'),
            ('last_rejection_reason', self._last_rejection or ''),
        ]
        values += [(f'planner.{name}', planner.describe())
                   for name, planner in config.planners.items()]
        status.values = [KeyValue(key=key, value=value) for key, value in values]
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        message.status = [status]
        self._diagnostics_pub.publish(message)


def make_executor(context=None):
    """Return an EventsExecutor where rclpy has one, else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until(executor, stop: threading.Event, context=None, period: float = 0.1) -> None:
    """
    Spin `executor` until `stop` is set or the context shuts down.

    A spin_once loop rather than executor.spin(): with the Jazzy PyPI wheels,
    EventsExecutor.spin() runs a timer once and then stalls, while spin_once serves timers,
    subscriptions and services at full rate.
    """
    context = context or rclpy.get_default_context()
    while not stop.is_set() and context.ok():
        executor.spin_once(timeout_sec=period)


def run_node(node_factory, name: str, args: Optional[Sequence[str]] = None) -> int:
    """
    Create a node, spin it until SIGINT/SIGTERM, shut down cleanly; return the exit status.

    A ParameterError from the factory is one FATAL log line naming the parameter, status 1.
    Shared by the package's executables.
    """
    # Our handlers first: a signal during start-up then also ends in a clean exit.
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(node_factory, name, args, stop)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _run(node_factory, name: str, args: Optional[Sequence[str]], stop: threading.Event) -> int:
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # bad --ros-args (unreadable params file ...)
        print(f'{name}: cannot start: {error}', file=sys.stderr)
        return 1
    status = 0
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        spin_until(executor, stop)
    except ParameterError as error:
        get_logger(name).fatal(str(error))
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def main(args: Optional[Sequence[str]] = None) -> int:
    """Entry point of the trajectory_generator executable; returns the exit status."""
    # The planned trajectory is built on a worker thread: hand the interpreter back to the
    # setpoint timer often (the default switch interval, 5 ms, would delay ticks).
    sys.setswitchinterval(2e-4)
    return run_node(TrajectoryGenerator, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
