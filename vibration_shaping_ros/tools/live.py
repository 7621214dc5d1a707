"""
Talking to a running trajectory_generator and a response topic; one move measured through ROS.

Shared by the demo (tools/demo.py) and `vibration-shaping tune` (tools/tune.py). Everything is
judged on what ROS delivers:
  - a move: the goal goes to <generator>/goal (or <generator>/excitation_goal); it is accepted
    once the generator's /diagnostics count it and its ~/planned_trajectory arrives, refused
    once they count a rejection (MoveRefused, with the generator's reason). It starts at the
    plan's stamp and lasts the diagnostics' planned_duration_s;
  - the residual vibration of a joint: its peak |response| after its motion ended (the plan
    tells when each joint comes to rest; the slowest one ends the move);
  - its settle time: from the move's start until its motion ended and |response| stays below
    the tolerance for good. "For good" is judged on what was recorded: below the tolerance
    for QUIET_S (more than two periods of the slowest mode of the example arm) after the move;
    a move that does not settle within the time allowed is reported as not settled, with the
    time recorded.

The response topic is a sensor_msgs/JointState whose `position` is the signal, one entry per
joint, stamped at the instant it describes (flexible_axis_sim's ~/deflection, or its
~/load_acceleration). Times are integer nanoseconds of the ROS clock; positions in the joints'
units.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import threading
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

TOLERANCE = 1e-4
"""Default settle tolerance, in the response's unit (0.1 mrad on revolute joints)."""
QUIET_S = 1.0
"""A response below the tolerance for this long after the move has settled (s)."""
GOAL_TIMEOUT_S = 10.0
"""Longest wait for a goal to be planned (s)."""
POLL_S = 0.005
"""Period (s) at which spin_until checks its condition."""
_NS = 1_000_000_000


class NodeError(RuntimeError):
    """The running nodes did not do what was asked in time; the message says what."""


class MoveRefused(NodeError):
    """The generator rejected a goal; the message is its reason."""


class Interrupted(Exception):
    """The session was asked to stop (Session.stop_requested) while it waited."""


@dataclass
class Run:
    """
    One move as recorded through ROS (times in s since the move started).

    `deflections` holds every response joint's value per sample (in `Session.names` order);
    `durations` (each joint's own motion), `residuals` and `settles` hold the figures of the
    measured joints, by name, and `duration_s`, `residual`, `residual_joint`, `settle_s` the
    move's and the worst of them.
    """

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
    durations: Dict[str, float] = field(default_factory=dict)
    residuals: Dict[str, float] = field(default_factory=dict)
    settles: Dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Move:
    """
    A goal the generator planned: its start (ns, the plan's stamp) and duration (s).

    `joint_ends` (ns) by joint: the first sample of the plan from which the joint rests (its
    motion ends up to one plan period before), at most the move's end.
    """

    goal_ns: int
    duration_s: float
    joint_ends: Mapping[str, int] = field(default_factory=dict)

    @property
    def end_ns(self) -> int:
        """Return the instant (ns) the move ends (its slowest joint)."""
        return self.goal_ns + int(round(self.duration_s * _NS))

    def end_of(self, joint: str) -> int:
        """Return the instant (ns) `joint` rests from (the move's end if the plan lacks it)."""
        return self.joint_ends.get(joint, self.end_ns)


def _stamp_ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


def namespace_of(node: str) -> str:
    """'/ns/trajectory_generator' -> '/ns'; '/trajectory_generator' -> '/'."""
    return node.rsplit('/', 1)[0] or '/'


class Session:
    """
    A ROS node of its own: goals out; the response, plans, diagnostics (and setpoints) in.

    `generator` is the generator's fully qualified node name; its `joint_trajectory` stream
    (in the generator's namespace) is recorded in `setpoints` when `setpoints` is True.
    `stop_requested` is polled while waiting: when it returns True, spin_until raises
    Interrupted. The node is spun by a thread of its own from construction to close(); the
    lists it fills only grow.
    """

    def __init__(self, context, generator: str = '/trajectory_generator',
                 response: str = '/flexible_axis_sim/deflection',
                 name: str = 'vibration_shaping_demo', setpoints: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from vibration_shaping_ros.nodes.runtime import make_executor
        from vibration_shaping_ros.nodes.trajectory_generator import PLANNED_TRAJECTORY_QOS

        self.context = context
        self.generator = generator
        self.response = response
        self.node = Node(name, context=context)
        self.names: List[str] = []
        self.samples: List[Tuple[int, Tuple[float, ...]]] = []
        self.plans: List[JointTrajectory] = []
        self.diagnostics: Dict[str, str] = {}
        self.setpoint_names: List[str] = []
        self.setpoints: List[Tuple[int, Tuple[float, ...], Tuple[float, ...],
                                   Tuple[float, ...]]] = []
        self.stop_requested: Callable[[], bool] = lambda: False
        self._joint_state = JointState
        self._sent: Optional[Tuple[int, int]] = None  # plans, rejections before the last goal
        self.node.create_subscription(JointState, response, self._on_response, 2000)
        self.node.create_subscription(JointTrajectory, f'{generator}/planned_trajectory',
                                      self.plans.append, PLANNED_TRAJECTORY_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)
        self.streams_setpoints = setpoints
        if setpoints:
            stream = f'{namespace_of(generator).rstrip("/")}/joint_trajectory'
            self.node.create_subscription(JointTrajectory, stream, self._on_setpoint, 1000)
        self.goal_pub = self.node.create_publisher(JointState, f'{generator}/goal', 10)
        self.excitation_pub = self.node.create_publisher(JointState,
                                                         f'{generator}/excitation_goal', 10)
        self.parameters = AsyncParameterClient(self.node, generator)
        self.executor = make_executor(context)
        self.executor.add_node(self.node)
        # The executor spins in a thread of its own, so that a slow check of the main thread
        # never makes it fall behind a 1 kHz response (its queue would drop samples).
        self._stop = threading.Event()
        self._spinner = threading.Thread(target=self._spin, daemon=True,
                                         name='vibration_shaping_session')
        self._spinner.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def _on_response(self, message) -> None:
        if not self.names:
            self.names = list(message.name)
        self.samples.append((_stamp_ns(message.header.stamp), tuple(message.position)))

    def _on_diagnostics(self, message) -> None:
        for status in message.status:
            if status.hardware_id == self.generator:
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def _on_setpoint(self, message) -> None:
        if not message.points:
            return
        if not self.setpoint_names:
            self.setpoint_names = list(message.joint_names)
        point = message.points[0]
        self.setpoints.append((_stamp_ns(message.header.stamp), tuple(point.positions),
                               tuple(point.velocities), tuple(point.accelerations)))

    def counter(self, key: str) -> int:
        """Return a counter of the generator's latest diagnostics (0 before any)."""
        return int(self.diagnostics.get(key, '0') or 0)

    def spin_until(self, predicate: Callable[[], bool], timeout: float,
                   processes: Sequence[Any] = ()) -> bool:
        """
        Spin until `predicate()` holds (True) or `timeout` s pass (False).

        `processes` (objects with alive(), output() and name) are checked on the way: one that
        exited raises NodeError. Raises Interrupted when stop_requested() says so.
        """
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if self.stop_requested():
                raise Interrupted()
            for process in processes:
                if not process.alive():
                    raise NodeError(f'{process.name} exited early:\n{process.output()}')
            if time.monotonic() > deadline:
                return False
            time.sleep(POLL_S)

    def call(self, future, what: str, timeout: float = 10.0):
        """Wait for a service `future` and return its result (NodeError on a timeout)."""
        if not self.spin_until(future.done, timeout):
            raise NodeError(f'{self.generator} did not answer {what} within {timeout:g} s')
        return future.result()

    def get_parameters(self, names: Sequence[str]) -> Dict[str, Any]:
        """Return the generator's values of `names` (None for unset ones; arrays as lists)."""
        from rcl_interfaces.msg import ParameterType
        from rclpy.parameter import parameter_value_to_python

        # (the service answers nothing at all if one name is declared but unset: ask for the
        # set ones only)
        types = self.call(self.parameters.get_parameter_types(list(names)),
                          'get_parameter_types').types
        known = [name for name, type_ in zip(names, types)
                 if type_ != ParameterType.PARAMETER_NOT_SET]
        result = self.call(self.parameters.get_parameters(known), 'get_parameters')
        values = dict.fromkeys(names)
        for name, value in zip(known, result.values):
            value = parameter_value_to_python(value)
            if value is not None and not isinstance(value, (str, bool, int, float)):
                value = list(value)
            values[name] = value
        return values

    def set_parameters(self, values: Mapping[str, Any]) -> Optional[str]:
        """Set `values` together (set_parameters_atomically); return the refusal, None if set."""
        from rclpy.parameter import Parameter

        result = self.call(self.parameters.set_parameters_atomically(
            [Parameter(name, value=value) for name, value in values.items()]),
            'set_parameters_atomically').result
        return None if result.successful else (result.reason or 'refused')

    def set_method(self, profile: str, shaper: str) -> Optional[str]:
        """Set the generator's profile and shaper; return the refusal reason, None if done."""
        return self.set_parameters({'profile': profile, 'shaper': shaper})

    def send_goal(self, positions: Sequence[float], names: Optional[Sequence[str]] = None,
                  excitation: bool = False) -> None:
        """Publish a goal (default: every response joint) on ~/goal or ~/excitation_goal."""
        publisher = self.excitation_pub if excitation else self.goal_pub
        self._sent = (len(self.plans), self.counter('goals_rejected'))
        publisher.publish(self._joint_state(name=list(self.names if names is None else names),
                                            position=[float(p) for p in positions]))

    def goal_in_flight(self) -> bool:
        """
        Whether the last goal sent may still move a joint.

        It may until the generator refused it (a rejection counted), or its plan arrived and
        the response has reached the plan's last point (the response lags a little: this errs
        on the side of "in flight").
        """
        if self._sent is None:
            return False
        plans, rejected = self._sent
        if self.counter('goals_rejected') > rejected:
            self._sent = None
        elif len(self.plans) > plans and self.samples:
            plan = self.plans[-1]
            end = _stamp_ns(plan.header.stamp) + _stamp_ns(plan.points[-1].time_from_start)
            if self.samples[-1][0] >= end:
                self._sent = None
        return self._sent is not None

    def close(self) -> None:
        """Stop spinning, destroy the node and its executor."""
        self._stop.set()
        self._spinner.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()


# ---------------------------------------------------------------------------------------------
# moves


def start_move(session: Session, positions: Sequence[float],
               names: Optional[Sequence[str]] = None, processes: Sequence[Any] = (),
               excitation: bool = False, label: str = 'move') -> Move:
    """Send a goal and wait until it is planned; MoveRefused with the generator's reason."""
    plans_before = len(session.plans)
    accepted_before = session.counter('goals_accepted')
    rejected_before = session.counter('goals_rejected')
    session.send_goal(positions, names, excitation)
    if not session.spin_until(lambda: session.counter('goals_rejected') > rejected_before
                              or (len(session.plans) > plans_before
                                  and session.counter('goals_accepted') > accepted_before),
                              GOAL_TIMEOUT_S, processes):
        raise NodeError(f'{label}: the goal was not accepted ({session.diagnostics})')
    if session.counter('goals_rejected') > rejected_before:
        raise MoveRefused(f'{label}: {session.generator} refused the goal: '
                          f'{session.diagnostics.get("last_rejection_reason", "")}')
    plan = session.plans[-1]
    goal_ns = _stamp_ns(plan.header.stamp)
    duration = session.diagnostics.get('planned_duration_s')
    if duration:
        seconds = float(duration)
    else:  # the last point of the plan: the first sample at or after the end
        seconds = _stamp_ns(plan.points[-1].time_from_start) / _NS
    move = Move(goal_ns, seconds)
    ends = {}
    for j, joint in enumerate(plan.joint_names):
        moving = [k for k, point in enumerate(plan.points)
                  if point.velocities[j] != 0.0 or point.accelerations[j] != 0.0]
        rest = min(moving[-1] + 1, len(plan.points) - 1) if moving else 0
        ends[joint] = min(goal_ns + _stamp_ns(plan.points[rest].time_from_start), move.end_ns)
    return Move(goal_ns, seconds, ends)


def columns_of(session: Session, names: Optional[Sequence[str]]) -> List[int]:
    """Indexes of `names` (default: all) in the response's joints."""
    if names is None:
        return list(range(len(session.names)))
    missing = [name for name in names if name not in session.names]
    if missing:
        raise NodeError(f'{session.response} has no joint {", ".join(missing)} (it has '
                        f'{", ".join(session.names)})')
    return [session.names.index(name) for name in names]


def is_still(session: Session, level: float, columns: Sequence[int]) -> bool:
    """Whether every |response| of `columns` stayed below `level` for the last QUIET_S / 2."""
    window = int(QUIET_S / 2 * _NS)
    samples = session.samples
    if not samples or samples[-1][0] - samples[0][0] < window:
        return False
    newest = samples[-1][0]
    for stamp, values in reversed(samples):
        if newest - stamp > window:
            return True
        if max(abs(values[c]) for c in columns) > level:
            return False
    return False


def wait_still(session: Session, level: float, timeout: float, processes: Sequence[Any] = (),
               names: Optional[Sequence[str]] = None) -> bool:
    """Wait until every |response| of `names` stayed below `level` for QUIET_S / 2."""
    columns = columns_of(session, names)
    return session.spin_until(lambda: is_still(session, level, columns), timeout, processes)


def measure(session: Session, run: Run, target: Sequence[float], processes: Sequence[Any],
            max_settle_s: float, names: Optional[Sequence[str]] = None,
            tolerance: float = TOLERANCE) -> None:
    """Move `names` (default: all) to `target` and fill `run` from what ROS delivers."""
    columns = columns_of(session, names)
    move = start_move(session, target, names, processes, label=run.label)
    run.goal_ns, run.duration_s = move.goal_ns, move.duration_s
    end_ns = move.end_ns
    ends = {c: move.end_of(session.names[c]) for c in columns}
    first = next((i for i in range(len(session.samples) - 1, -1, -1)
                  if session.samples[i][0] < run.goal_ns - _NS // 10), -1) + 1
    last_above: Dict[int, Optional[int]] = dict.fromkeys(columns)
    scanned = [first]

    def settled() -> bool:
        samples = session.samples
        for stamp, values in samples[scanned[0]:]:
            for c in columns:
                if abs(values[c]) > tolerance:
                    last_above[c] = stamp
        scanned[0] = len(samples)
        if not samples or samples[-1][0] < end_ns:
            return False
        since = max([end_ns] + [s for s in last_above.values() if s is not None])
        return samples[-1][0] - since >= QUIET_S * _NS

    run.settled = session.spin_until(settled, run.duration_s + max_settle_s + QUIET_S + 5.0,
                                     processes)
    samples = session.samples[first:]
    run.times = [(stamp - run.goal_ns) / _NS for stamp, _ in samples]
    run.deflections = [values for _, values in samples]
    recorded_s = (samples[-1][0] - run.goal_ns) / _NS if samples else math.nan
    for c in columns:
        name = session.names[c]
        run.durations[name] = (ends[c] - run.goal_ns) / _NS
        run.residuals[name] = max((abs(values[c]) for stamp, values in samples
                                   if stamp > ends[c]), default=math.nan)
        settle_ns = max(ends[c], last_above[c] if last_above[c] is not None else ends[c])
        run.settles[name] = (settle_ns - run.goal_ns) / _NS if run.settled else recorded_s
    if any(stamp > end_ns for stamp, _ in samples):
        run.residual_joint = max(run.residuals, key=run.residuals.__getitem__)
        run.residual = run.residuals[run.residual_joint]
    run.settle_s = max(run.settles.values()) if run.settles else math.nan
