"""
trajectory_generator: goals in, shaped setpoints out.

Topics (names relative to the node's namespace):
  ~/goal               sensor_msgs/JointState in: target positions (a subset of the joints)
  ~/trajectory         trajectory_msgs/JointTrajectory in: a given trajectory for every joint
                       (a MoveIt plan), shaped from rest (core/trajectory_shaping.py: one
                       common filter chain, slowed by uniform time scaling until every limit
                       holds); refused with the reason otherwise
  ~/excitation_goal    sensor_msgs/JointState in: like ~/goal, for joints at rest only, each
                       planned once unshaped and time-optimal (see below); used to identify
                       the modes (`vibration-shaping tune`)
  joint_trajectory     trajectory_msgs/JointTrajectory out: one point per tick at rate_hz,
                       the planned motion sampled at header.stamp (time_from_start 0)
  ~/planned_trajectory trajectory_msgs/JointTrajectory out (transient local, depth 1): the
                       whole motion after each plan, for a joint_trajectory_controller: the
                       points of core/controller_points, whose interpolation by the
                       controller is the motion (the first at header.stamp; built when no
                       goal waits, or once it has
                       been wanted for PLANNED_MAX_DEFER: plans in between are published
                       together, as one)
  /diagnostics         diagnostic_msgs/DiagnosticArray out: ~1 Hz, and within
                       DIAGNOSTICS_MIN_INTERVAL after goals and planner faults

Two processes. This one (the node) only takes goals in, samples and publishes: the 1 kHz
tick evaluates each joint's SampleTable (plain floats, core/sampler.py) and overwrites the
values of a serialized message (nodes/trajectory_cdr.py). A planner process of its own
(nodes/planner_process.py, no rclpy) plans the goals and builds ~/planned_trajectory; the two
exchange small pickled messages over a socket pair, so planning never waits for the stream
nor the stream for planning.

Each joint has its own core ShapedMotion. A goal for a joint at rest is planned with the
current parameters and starts when its plan is ready (the `synchronization` parameter says
how the joints of a batch move together: core/synchronization.py); a goal for a moving joint
replans that motion (same filter chain, so the stream stays continuous and the cancelled
modes stay cancelled) from the instant the new plan takes over; new parameters therefore
apply to a joint's next goal from rest.

Excitation goals (~/excitation_goal) excite the modes as much as the limits allow, to measure
them: each joint of the goal is planned (in the planner process, as any goal) with a plain
ruckig profile within its limits (no smoothing, no shaper, not synchronised with other
joints), whatever the profile and shaper parameters say; its next goal is planned as usual
again. Only joints at rest take one: a joint that moves, or has a goal waiting to be planned
or being planned, refuses the whole excitation goal with a reason (log, /diagnostics,
goals_rejected). A goal sent during an excitation replans it as any motion is replanned (its
filter chain: none).

Goals are coalesced: the goal callback only validates a goal (cheap) and stores it as the
pending goal of its joints (the latest goal of a joint wins); whatever is pending goes to the
planner as one batch, the next batch once its reply is in (and, while goals keep coming, after
a pause as long as the last batch's planning, PLANNER_DUTY, so that a goal storm does not keep
the planner busy with plans superseded at once). A replan takes over at an instant a
little ahead (`lookahead`, about twice the recent round trip to the planner): until then the
stream samples the previous motion, which the replanned one continues exactly. A plan that is
ready too late (the stream already sampled its instant) is dropped and its goals are planned
again with a longer look-ahead.

The planner process may fail: if it exits, or leaves a request unanswered for PLANNER_TIMEOUT s
(more with profile auto), it is killed and restarted (nodes/planner_process.py,
PlannerProcess). Meanwhile the stream goes on (it holds or finishes the motions it has),
/diagnostics reports the fault, and goals are refused with the reason until the planner is
back. Goals received while the planner starts up wait for it.

Time: the motions are planned on a local axis, seconds since the clock reading at start-up
(`time_origin_ns`; `stamp_time` converts a stamp), so that every instant is resolved to far
below a nanosecond. Published stamps are the clock's own readings.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import gc
import math
import sys
import threading
from time import monotonic
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from vibration_shaping_ros.core.hermite import CUBIC, QUINTIC
from vibration_shaping_ros.core.trajectory_shaping import JointTrajectory as TrajectoryInput
from vibration_shaping_ros.core.trajectory_shaping import validate_trajectory
from vibration_shaping_ros.nodes.affinity import pin_process
from vibration_shaping_ros.nodes.parameters import (
    declare_generator_parameters,
    generator_config_from_node,
    generator_config_from_values,
    generator_parameter_names,
    GeneratorConfig,
    ParameterError,
    ParameterGuard,
)
from vibration_shaping_ros.nodes.planner_process import (
    BuildReply,
    BuildRequest,
    PathDeviation,
    PlannedMotion,
    PlannerProcess,
    PlanReply,
    PlanRequest,
    Ready,
    Setup,
    WorkItem,
)
from vibration_shaping_ros.nodes.runtime import run_node, stamp_to_ns
from vibration_shaping_ros.nodes.trajectory_cdr import SetpointEncoder

NODE_NAME = 'trajectory_generator'
DIAGNOSTICS_PERIOD = 1.0  # s
DIAGNOSTICS_MIN_INTERVAL = 0.05  # s: diagnostics after goals, at most this often
REJECTION_LOG_THROTTLE = 1.0  # s
GOAL_LOG_THROTTLE = 1.0  # s
LOOKAHEAD_INITIAL = 0.02  # s
LOOKAHEAD_MAX = 0.5  # s
LOOKAHEAD_FACTOR = 2.0  # look-ahead / the last round trip to the planner
LOOKAHEAD_DECAY = 0.9  # per plan, down to LOOKAHEAD_FACTOR x the round trip
#: A request the planner process leaves unanswered this long (s) is a hang: it is killed and
#: restarted. With profile auto a batch may take AUTO_PLAN_TIMEOUT more per joint (an auto
#: plan takes tens of ms to a second or two); a Setup (parameter change) up to
#: planner_process.START_TIMEOUT_S (auto designs its shapers then).
PLANNER_TIMEOUT = 5.0
AUTO_PLAN_TIMEOUT = 10.0
#: A batch with a given trajectory may take this much more (s): its shaping searches the
#: fastest pace that holds the limits (0.1 to 2 s for a MoveIt plan of tens of points).
TRAJECTORY_PLAN_TIMEOUT = 20.0
#: The planner process's command line (None: planner_process.planner_command()).
PLANNER_COMMAND: Optional[Sequence[str]] = None
#: ~/planned_trajectory is built when no goal waits for the planner, or once it has been
#: wanted for this long (s) during a stream of goals.
PLANNED_MAX_DEFER = 0.5
#: The planner process plans at most this share of the time while goals keep coming: after a
#: batch that took it t s, the next is sent no sooner than min(t (1 / PLANNER_DUTY - 1),
#: PLANNER_MAX_HOLD) s after its reply (the tick sends it when due). A goal after a pause is
#: sent at once; during a goal storm most plans would be superseded within milliseconds, and
#: planning flat out takes a core from the stream and the rest of the machine.
PLANNER_DUTY = 0.5
PLANNER_MAX_HOLD = 0.02  # s: (profile auto's plans take up to seconds)

PLANNED_TRAJECTORY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


class GoalRejected(ValueError):
    """A goal the node refuses; the message says why."""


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


@dataclass(frozen=True)
class _Batch:
    """A PlanRequest in flight and the pending goals it took."""

    serial: int
    generation: int
    pending: Dict[str, Tuple[float, int]]  # joint -> (position, goal serial)
    count: int  # goals taken
    start: float  # motion time the request was sent at (its `now`)
    lookahead: float


class TrajectoryGenerator(Node):
    """Plans shaped motions to the goals it receives (in a process of its own), streams them."""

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
        self._lock = threading.Lock()  # shared by the executor and the planner's reader thread
        self._stopping = False
        # The stream's CPUs (the middleware's threads so far and all later ones); the planner
        # gets its own (Setup.cpus), never inherited from the stream.
        pin_process(self._config.stream_cpus)
        # First the planner process: it starts up while the rest is set up.
        self._planner = PlannerProcess(self._setup(), self._on_planner_message,
                                       self._on_planner_fault, PLANNER_TIMEOUT, PLANNER_COMMAND)
        ParameterGuard(self, generator_parameter_names(names), generator_config_from_values,
                       self._apply_config)

        self._clock = self.get_clock()
        # Motions live on a local time axis: seconds since this clock reading (integer ns).
        # Near zero a double resolves far below a nanosecond, where absolute clock seconds
        # (~1.8e9) are only 0.24 us apart: limit checks and samples stay exact to rounding.
        self._time_origin_ns: int = self._clock.now().nanoseconds
        now = self._now()
        # Per joint, the motions by valid_from: the first is in effect, each later one takes
        # over at its valid_from (a replan waiting for its instant). The tick drops the past.
        self._schedules: Dict[str, List[PlannedMotion]] = {
            name: [PlannedMotion.of(self._config.planners[name].hold(position, now), True)]
            for name, position in zip(self._names, self._config.initial_positions)}
        self._ordered = [self._schedules[name] for name in self._names]  # the tick's order
        self._motion_generation = {name: self._generation for name in self._names}
        self._reported_stale = -1
        self._pending: Dict[str, Tuple[float, int]] = {}  # joint -> (position, goal serial)
        self._excitations: Dict[str, int] = {}  # joint -> serial of its excitation goal
        self._trajectory: Optional[Tuple[int, TrajectoryInput]] = None  # pending, its serial
        self._shaped: Optional[Tuple[float, float, float]] = None  # the last one's figures
        self._pending_goals = 0  # valid goals received and not sent to the planner yet
        self._goal_serial = 0
        self._in_flight: Optional[_Batch] = None
        self._request_serial = 0
        self._ready_pid: Optional[int] = None  # the planner process that said Ready last
        self._last_sample = -math.inf  # the latest instant the stream sampled
        self._lookahead = LOOKAHEAD_INITIAL
        self._batch_not_before = -math.inf  # monotonic instant the next batch may be sent

        self._goals_accepted = 0  # planned (wholly or for the joints no later goal took)
        self._goals_superseded = 0  # valid, but every joint taken by a later goal first
        self._goals_rejected = 0
        self._plans_late = 0
        self._replans_failed = 0  # replans the core refused (their goals were tried again)
        self._last_rejection: Optional[str] = None
        self._last_goal_time: Optional[float] = None
        self._planning_s = 0.0  # the planner's time for its last batch
        self._round_trip_s = 0.0  # request sent -> reply committed, last batch
        self._planned_duration = 0.0
        self._planned_end = now
        self._diagnostics_due = False
        self._rejection_log_next = -math.inf  # monotonic instant of the next rejection log
        self._rejections_unlogged = 0
        self._log_next: Dict[str, float] = {}  # kind -> monotonic instant of its next log
        self._planned_due = False  # a plan is not yet in ~/planned_trajectory
        self._planned_wanted: Optional[float] = None  # monotonic instant a plan became wanted
        self._build_in_flight = False
        self._last_synchronization = ''  # how the last batch was synchronised
        # the last ~/planned_trajectory published (its figures; its bytes are let go)
        self._planned_reply = BuildReply(0)
        self._planned_deviation = PathDeviation(0, 0.0)  # of the last one (its serial's)

        self._encoder = SetpointEncoder(self._names)
        self._setpoint_pub = self.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self._planned_pub = self.create_publisher(JointTrajectory, '~/planned_trajectory',
                                                  PLANNED_TRAJECTORY_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._goal_sub = self.create_subscription(JointState, '~/goal', self._on_goal, 10)
        self._excitation_sub = self.create_subscription(JointState, '~/excitation_goal',
                                                        self._on_excitation_goal, 10)
        self._trajectory_sub = self.create_subscription(JointTrajectory, '~/trajectory',
                                                        self._on_trajectory, 10)
        self._timer = self.create_timer(1.0 / self._config.rate_hz, self._on_tick)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._diagnostics_due_timer = self.create_timer(DIAGNOSTICS_MIN_INTERVAL,
                                                        self._publish_due_diagnostics)
        self.get_logger().info(f'{len(self._names)} joint(s) {", ".join(self._names)}: '
                               f'{self._config.describe()}; planner process {self._planner.pid}')

    def destroy_node(self) -> None:
        """Stop the planner process (it exits once its socket closes), then destroy the node."""
        planner = getattr(self, '_planner', None)
        if planner is not None:
            with self._lock:
                self._stopping = True
            planner.close()
        super().destroy_node()

    # ---- time and state ---------------------------------------------------------------------

    @property
    def time_origin_ns(self) -> int:
        """Clock reading (ns) at which the node's motion time axis is 0."""
        return self._time_origin_ns

    def time_of(self, nanoseconds: int) -> float:
        """Return the motion time (s) of a clock reading (ns): exact difference, one rounding."""
        return (nanoseconds - self._time_origin_ns) * 1e-9

    def stamp_time(self, stamp: Time) -> float:
        """Return the motion time (s) of a header stamp."""
        return self.time_of(stamp_to_ns(stamp))

    def _now(self) -> float:
        return self.time_of(self._clock.now().nanoseconds)

    @property
    def config(self) -> GeneratorConfig:
        """Return the configuration the next goal from rest is planned with."""
        return self._config

    @property
    def planner(self) -> PlannerProcess:
        """Return the planner process (state, pid, restarts, last_fault)."""
        return self._planner

    @property
    def motions(self) -> Dict[str, object]:
        """
        Return the latest core motion of each joint (a new mapping).

        A replanned motion takes over from the previous one at its valid_from, which may
        still be a few milliseconds ahead. (Decoded from what the planner sent: for tests and
        tools, not for the stream.)
        """
        with self._lock:
            latest = {name: schedule[-1] for name, schedule in self._schedules.items()}
        return {name: motion.motion for name, motion in latest.items()}

    def _moving(self, now: float) -> List[str]:
        with self._lock:
            return [name for name in self._names if now < self._schedules[name][-1].end_time]

    def _setup(self) -> Setup:
        config = self._config
        return Setup(self._generation, self._names, dict(config.planners),
                     config.synchronization, config.planner_cpus)

    # ---- parameters -------------------------------------------------------------------------

    def _apply_config(self, config: GeneratorConfig) -> None:
        pin_process(config.stream_cpus)
        with self._lock:
            self._config = config
            self._generation += 1
            setup = self._setup()
        self._planner.configure(setup)  # before any request of the new generation
        moving = self._moving(self._now())
        text = config.describe()
        if moving:
            self.get_logger().info(f'new parameters ({text}) apply to the next goal from rest; '
                                   f'{", ".join(moving)} keep(s) the current motion')
        else:
            self.get_logger().info(f'new parameters: {text}')

    # ---- goals ------------------------------------------------------------------------------

    def _on_goal(self, message: JointState) -> None:
        """Validate a goal and make it the pending goal of its joints (the planner plans)."""
        self._take_goal(message, False)

    def _on_excitation_goal(self, message: JointState) -> None:
        """Validate an excitation goal (joints at rest only) and make it pending, unshaped."""
        self._take_goal(message, True)

    def _on_trajectory(self, message: JointTrajectory) -> None:
        """
        Take a given trajectory (a MoveIt plan) for every joint, from rest; or refuse it.

        It is checked here as the controller would check it (and for what shaping needs:
        core/trajectory_shaping.validate_trajectory), made the pending goal of every joint,
        and shaped by the planner process. A later goal for some joint, before it is
        planned, supersedes it.
        """
        try:
            trajectory = TrajectoryInput.from_message(message)
        except (TypeError, ValueError) as error:  # (a message that is not one)
            self._reject(f'trajectory refused: {error}')
            return
        config = self._config
        refusal = validate_trajectory(trajectory, config.joints)
        if refusal is None and config.profile == 'auto':
            refusal = 'profile auto does not shape trajectories: choose a profile'
        with self._lock:
            if refusal is None:
                refusal = self._start_refusal(self._names, 'trajectory', True)
            if refusal is None:
                self._goal_serial += 1
                last = dict(zip(trajectory.joint_names, trajectory.points[-1].positions))
                self._pending.update((name, (last[name], self._goal_serial))
                                     for name in self._names)
                self._trajectory = (self._goal_serial, trajectory)
                self._pending_goals += 1
                self._dispatch()
        if refusal is not None:
            self._reject(f'trajectory refused: {refusal}')

    def _take_goal(self, message: JointState, excitation: bool) -> None:
        """Validate a goal, make it pending and dispatch it, or reject it with the reason."""
        prefix = 'excitation goal: ' if excitation else ''
        try:
            goal = parse_goal(message, self._config)
        except GoalRejected as error:
            self._reject(f'{prefix}{error}')
            return
        with self._lock:
            refusal = self._start_refusal(goal, 'excitation' if excitation else 'goal',
                                          excitation)
            if refusal is not None:
                refusal = prefix + refusal
            else:
                self._goal_serial += 1
                self._pending.update((name, (position, self._goal_serial))
                                     for name, position in goal.items())
                if excitation:
                    self._excitations.update((name, self._goal_serial) for name in goal)
                self._pending_goals += 1
                self._dispatch()
        if refusal is not None:
            self._reject(refusal)

    def _take_trajectory(self, pending: Dict[str, Tuple[float, int]]
                         ) -> Optional[TrajectoryInput]:
        """
        Return the pending trajectory if every joint still waits for it (lock held).

        If a later goal took some joints first, the trajectory is superseded: its other
        joints' entries leave `pending` (the batch counts it as superseded).
        """
        if self._trajectory is None:
            return None
        (serial, trajectory), self._trajectory = self._trajectory, None
        mine = [name for name, (_, owner) in pending.items() if owner == serial]
        if len(mine) == len(self._names):
            return trajectory
        for name in mine:
            del pending[name]
        return None

    def _start_refusal(self, names: Iterable[str], what: str, from_rest: bool
                       ) -> Optional[str]:
        """Return why `what` for `names` cannot be planned now, or None (lock held)."""
        if self._planner.state == 'restarting':
            return (f'planner process restarting after a fault ({self._planner.last_fault}): '
                    f'{what} not planned')
        busy = self._not_at_rest(names) if from_rest else []
        if busy:
            article = 'an' if what[0] in 'aeiou' else 'a'
            return f'{", ".join(busy)} not at rest ({article} {what} starts from rest only)'
        return None

    def _not_at_rest(self, goal: Iterable[str]) -> List[str]:
        """Return the joints of `goal` that move or whose goal waits or is planned (lock held)."""
        now = self._now()
        planning = self._in_flight.pending if self._in_flight is not None else {}
        return [name for name in goal if name in self._pending or name in planning
                or now < self._schedules[name][-1].end_time]

    def _dispatch(self, stamp_ns: Optional[int] = None) -> None:
        """
        Send the pending goals as one batch, or a ~/planned_trajectory build (lock held).

        One batch at a time; a build when no goal waits (or once it waited PLANNED_MAX_DEFER),
        one at a time, stamped `stamp_ns` (the commit just made) or else now.
        """
        planner = self._planner
        if self._stopping or not planner.ready:
            return
        if self._in_flight is None and self._pending:
            if monotonic() < self._batch_not_before:
                return  # (PLANNER_DUTY: the tick sends it when due)
            now = self._now()
            pending, self._pending = self._pending, {}
            count, self._pending_goals = self._pending_goals, 0
            trajectory, kind = self._take_trajectory(pending), {}
            if trajectory is not None:
                kind = dict.fromkeys(self._names, 'trajectory')
            kind.update((name, 'excitation') for name, (_, serial) in pending.items()
                        if self._excitations.get(name) == serial)
            self._request_serial += 1
            items = tuple(WorkItem(name, self._schedules[name][-1].ref, position,
                                   kind.get(name, 'goal'))
                          for name, (position, serial) in pending.items())
            request = PlanRequest(self._request_serial, self._generation, now,
                                  now + self._lookahead, items, trajectory,
                                  {name: self._schedules[name][-1].ref
                                   for name in self._config.scheduling_joints})
            allowance = PLANNER_TIMEOUT + (AUTO_PLAN_TIMEOUT * len(items)
                                           if self._config.profile == 'auto' else 0.0)
            if trajectory is not None:
                allowance += TRAJECTORY_PLAN_TIMEOUT
            if planner.send(request, allowance):
                self._in_flight = _Batch(request.serial, request.generation, pending, count,
                                         now, self._lookahead)
            else:  # the planner just failed: its fault handler refuses these goals
                self._pending, self._pending_goals = pending, count
            return
        overdue = (self._planned_wanted is not None
                   and monotonic() - self._planned_wanted >= PLANNED_MAX_DEFER)
        if (self._planned_due and not self._build_in_flight
                and ((self._in_flight is None and not self._pending) or overdue)):
            if stamp_ns is None:
                stamp_ns = self._clock.now().nanoseconds
            self._request_serial += 1
            request = BuildRequest(self._request_serial, stamp_ns, self.time_of(stamp_ns),
                                   {name: tuple(motion.ref for motion in schedule)
                                    for name, schedule in self._schedules.items()})
            if planner.send(request):
                self._planned_due = False
                self._build_in_flight = True

    def _on_planner_message(self, message: object) -> None:
        """Reader thread of the planner process: a reply."""
        if isinstance(message, PlanReply):
            self._on_plan_reply(message)
        elif isinstance(message, BuildReply):
            self._on_build_reply(message)
        elif isinstance(message, PathDeviation):
            with self._lock:
                self._planned_deviation = message
                self._diagnostics_due = True
        elif isinstance(message, Ready):
            with self._lock:
                self._diagnostics_due = True
                self._dispatch()
                first = self._ready_pid != message.pid
                self._ready_pid = message.pid
            if first:  # (not on parameter changes)
                again = ': goals are accepted again' if self._planner.restarts else ''
                self.get_logger().info(f'planner process {message.pid} ready{again}')

    def _on_planner_fault(self, reason: str) -> None:
        """Reader thread: the planner process died or hung (it is being restarted)."""
        with self._lock:
            batch, self._in_flight = self._in_flight, None
            count = (batch.count if batch is not None else 0) + self._pending_goals
            self._pending, self._pending_goals = {}, 0
            self._excitations.clear()  # (of goals pending or in flight: refused with them)
            self._trajectory = None
            if self._build_in_flight:
                self._build_in_flight = False
                self._planned_due = True
            line = self._count_rejection(f'planner process failed ({reason}): goal not '
                                         'planned', count) if count else None
            self._diagnostics_due = True
        self.get_logger().error(f'{reason}; the stream holds or finishes the current motions, '
                                'goals are refused until the planner process is back')
        if line:
            self.get_logger().warning(line)

    def _on_plan_reply(self, reply: PlanReply) -> None:
        """Commit the motions of a batch if they are in time (reader thread)."""
        logs: List[Tuple[str, str]] = []
        with self._lock:
            batch, self._in_flight = self._in_flight, None
            if batch is None or batch.serial != reply.serial or self._stopping:
                return
            pending, count = batch.pending, batch.count
            goal = {name: position for name, (position, _) in pending.items()}
            serials = {serial for _, serial in pending.values()}  # the goals these come from
            stamp_ns = self._clock.now().nanoseconds
            ready = self.time_of(stamp_ns)
            elapsed = max(0.0, ready - batch.start)
            self._planning_s, self._round_trip_s = reply.seconds, elapsed
            self._batch_not_before = monotonic() + min(
                reply.seconds * (1.0 / PLANNER_DUTY - 1.0), PLANNER_MAX_HOLD)
            if reply.error is not None or reply.rejected is not None:
                if reply.error is not None:
                    logs.append(('error', f'planning failed:\n{reply.error}'))
                    line = self._count_rejection('internal error while planning', count)
                else:
                    line = self._count_rejection(reply.rejected, len(serials),
                                                 superseded=count - len(serials))
                if line:
                    logs.append(('warning', line))
                self._dispatch()
            else:
                logs += self._commit(reply, batch, goal, serials, ready, elapsed, stamp_ns)
        self._log(logs)

    def _log(self, lines: List[Tuple[str, str]]) -> None:
        """
        Log (kind, text) lines; kinds 'goal' and 'replan' at most once per GOAL_LOG_THROTTLE.

        Throttled by hand: a line through rclpy's logger costs about half a millisecond of this
        process, throttled or not.
        """
        logger = self.get_logger()
        for kind, text in lines:
            if kind in ('goal', 'replan'):
                now = monotonic()
                if now < self._log_next.get(kind, -math.inf):
                    continue
                self._log_next[kind] = now + GOAL_LOG_THROTTLE
            if kind == 'error':
                logger.error(text)
            elif kind in ('warning', 'replan'):
                logger.warning(text)
            else:
                logger.info(text)

    def _commit(self, reply: PlanReply, batch: _Batch, goal: Dict[str, float], serials: set,
                ready: float, elapsed: float, stamp_ns: int) -> List[Tuple[str, str]]:
        """Put the motions of `reply` in the schedules, or retry the batch (lock held)."""
        pending, count, motions = batch.pending, batch.count, reply.motions
        logs = [('replan', f'{name}: replan to {goal[name]:.6g} failed ({reason}); '
                           'trying again') for name, reason in reply.failed.items()]
        # The `count` goals taken: those of which a joint is planned now are accepted; those
        # all of whose joints failed to replan stay pending; the others were superseded.
        planned = {serial for name, (_, serial) in pending.items() if name in motions}
        late = any(not motion.from_rest and motion.valid_from <= self._last_sample
                   for motion in motions.values())
        retry = pending if late else {name: pending[name] for name in reply.failed}
        for name, item in retry.items():
            self._pending.setdefault(name, item)  # a newer goal for the joint wins
        if late:
            # Too late: the stream has sampled the previous motion past the instant a replan
            # takes over. Plan again (unless newer goals came) with more margin.
            self._plans_late += 1
            self._lookahead = min(LOOKAHEAD_MAX, max(2.0 * batch.lookahead,
                                                     LOOKAHEAD_FACTOR * elapsed))
            self._pending_goals += count
            self._dispatch()
            return logs
        self._replans_failed += len(reply.failed)
        self._pending_goals += len(serials - planned)
        self._goals_superseded += count - len(serials)
        if not motions:
            self._dispatch()
            return logs
        self._lookahead = min(LOOKAHEAD_MAX, max(2.0 / self._config.rate_hz,
                                                 LOOKAHEAD_DECAY * batch.lookahead,
                                                 LOOKAHEAD_FACTOR * elapsed))
        stale = [name for name, motion in motions.items()
                 if not motion.from_rest and self._motion_generation[name] != self._generation]
        excited = {name for name in motions
                   if self._excitations.pop(name, None) == pending[name][1]}  # (done)
        for name, motion in motions.items():
            schedule = self._schedules[name]  # (in place: the tick holds these lists)
            if motion.from_rest:
                # At rest, it starts when its plan is ready: no part of it is skipped.
                schedule[:] = [motion.delayed(elapsed)]
                self._motion_generation[name] = batch.generation
            else:
                # valid_from >= the base's (the core replans no earlier): replace the base if
                # it has not taken over yet, else follow it.
                while len(schedule) > 1 and schedule[-1].valid_from >= motion.valid_from:
                    schedule.pop()
                schedule.append(motion)
        self._goals_accepted += len(planned)
        self._last_synchronization = reply.synchronization
        if reply.shaped is not None:
            self._shaped = reply.shaped
            scale, deviation, transition = reply.shaped
            logs.append(('info', f'trajectory shaped: time scale {scale:.4g}, path deviation '
                                 f'{deviation:.3g}, transition {transition:.3f} s'))
        if reply.note:
            logs.append(('replan', f'{", ".join(motions)}: {reply.note}'))
        self._last_rejection = None
        self._last_goal_time = ready  # the instant the new motions are in place
        self._planned_end = max(schedule[-1].end_time for schedule in self._ordered)
        self._planned_duration = max(0.0, self._planned_end - ready)
        self._diagnostics_due = True
        self._planned_due = True
        if self._planned_wanted is None:
            self._planned_wanted = monotonic()
        self._dispatch(stamp_ns)
        if stale and self._reported_stale != self._generation:
            self._reported_stale = self._generation
            logs.append(('info', f'{", ".join(stale)} replanned while moving: the new '
                                 'parameters apply to the next goal from rest'))
        logs.append(('goal', 'goal ' + ', '.join(
            f'{name}={goal[name]:.6g}' + (' (excitation, unshaped)' if name in excited else '')
            for name in motions) + f': {self._planned_duration:.3f} s'
                     + (f' ({count - len(serials)} goal(s) superseded)'
                        if count > len(serials) else '')))
        return logs

    def _on_build_reply(self, reply: BuildReply) -> None:
        """Publish the ~/planned_trajectory the planner built (reader thread)."""
        with self._lock:
            self._build_in_flight = False
            publish = reply.data is not None and not self._stopping
            if publish:
                self._planned_wanted = None if not self._planned_due else monotonic()
            if publish:
                self._planned_reply = replace(reply, data=None)
                self._diagnostics_due = True
        if reply.error is not None:
            self.get_logger().error(f'building ~/planned_trajectory failed:\n{reply.error}')
        if publish and self.context.ok():
            self._planned_pub.publish(reply.data)
        with self._lock:
            self._dispatch()

    def _count_rejection(self, reason: str, goals: int = 1, superseded: int = 0
                         ) -> Optional[str]:
        """Count rejected goals (lock held); return the line to log now, if any."""
        self._goals_rejected += goals
        self._goals_superseded += superseded
        self._last_rejection = reason
        self._diagnostics_due = True
        # Throttled by hand: rclpy's throttled logging costs more than the check itself.
        now = monotonic()
        if now < self._rejection_log_next:
            self._rejections_unlogged += goals
            return None
        self._rejection_log_next = now + REJECTION_LOG_THROTTLE
        unlogged, self._rejections_unlogged = self._rejections_unlogged, 0
        more = f' ({unlogged} more rejected since the last message)' if unlogged else ''
        return f'goal rejected: {reason}{more}'

    def _reject(self, reason: str, goals: int = 1, superseded: int = 0) -> None:
        with self._lock:
            line = self._count_rejection(reason, goals, superseded)
        if line:
            self.get_logger().warning(line)

    # ---- output -----------------------------------------------------------------------------

    def _on_tick(self) -> None:
        nanoseconds = self._clock.now().nanoseconds
        time = (nanoseconds - self._time_origin_ns) * 1e-9
        states = []
        with self._lock:
            if time > self._last_sample:
                self._last_sample = time
            for schedule in self._ordered:
                while len(schedule) > 1 and schedule[1].valid_from <= time:
                    del schedule[0]  # taken over for good: the first one is in effect
                states.append(schedule[0].table.state(time))
        positions, velocities, accelerations, _ = zip(*states)
        # Serialized bytes from a template (no message object to convert): this runs rate_hz
        # times a second.
        self._setpoint_pub.publish(self._encoder.encode(nanoseconds, positions, velocities,
                                                        accelerations))
        if self._pending and self._in_flight is None and monotonic() >= self._batch_not_before:
            with self._lock:  # goals held back by PLANNER_DUTY
                self._dispatch()

    def _publish_due_diagnostics(self) -> None:
        if self._diagnostics_due:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        now = self._now()
        moving = self._moving(now)
        planner = self._planner
        with self._lock:
            self._diagnostics_due = False
            counts = (self._goals_accepted, self._goals_superseded, self._goals_rejected,
                      self._plans_late, self._replans_failed)
            rejection = self._last_rejection
            planned_duration, planned_end = self._planned_duration, self._planned_end
            lookahead = self._lookahead
            planning, round_trip = self._planning_s, self._round_trip_s
            built, deviation = self._planned_reply, self._planned_deviation
            synchronization, shaped = self._last_synchronization, self._shaped
        state = planner.state
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: motion'
        status.hardware_id = self.get_fully_qualified_name()
        status.message = 'moving' if moving else 'idle'
        status.level = DiagnosticStatus.OK
        if rejection is not None:
            status.level = DiagnosticStatus.WARN
            status.message += '; last goal rejected'
        if state == 'restarting':
            status.level = DiagnosticStatus.ERROR
            status.message += '; planner process restarting after a fault, goals refused'
        config = self._config
        values = [
            ('state', 'moving' if moving else 'idle'),
            ('moving_joints', ', '.join(moving)),
            ('profile', config.profile),
            ('shaper', config.shaper),
            ('synchronization', config.synchronization),
            ('last_synchronization', synchronization),
            ('path_deviation', f'{deviation.path_deviation:.3g}'
             if deviation.serial == built.serial else ''),  # ('': on its way)
            ('trajectory_time_scale', '' if shaped is None else f'{shaped[0]:.6g}'),
            ('trajectory_path_deviation', '' if shaped is None else f'{shaped[1]:.3g}'),
            ('rate_hz', f'{config.rate_hz:g}'),
            ('planned_duration_s', f'{planned_duration:.6f}'),
            ('remaining_s', f'{max(0.0, planned_end - now):.6f}'),
            ('goals_accepted', str(counts[0])),
            ('goals_superseded', str(counts[1])),
            ('goals_rejected', str(counts[2])),
            ('plans_late', str(counts[3])),
            ('replans_failed', str(counts[4])),
            ('lookahead_s', f'{lookahead:.6f}'),
            ('last_goal_rejected', 'true' if rejection is not None else 'false'),
            ('last_rejection_reason', rejection or ''),
            ('planner_state', state),
            ('planner_pid', str(planner.pid or '')),
            ('planner_restarts', str(planner.restarts)),
            ('planner_last_fault', planner.last_fault or ''),
            ('planning_s', f'{planning:.6f}'),
            ('planner_round_trip_s', f'{round_trip:.6f}'),
            ('planned_points', str(built.points)),
            ('planned_interpolation', {QUINTIC: 'quintic', CUBIC: 'cubic'}.get(built.degree, '')),
            ('planned_built_ahead', 'true' if built.ahead else 'false'),
            ('planned_error_bound', ', '.join(
                f'{name} {value:.1e}' for name, value in zip(
                    ('position', 'velocity', 'acceleration', 'jerk'), built.relative_error))),
        ]
        values += [(f'planner.{name}', joint_planner.describe())
                   for name, joint_planner in config.planners.items()]
        status.values = [KeyValue(key=key, value=value) for key, value in values]
        message = DiagnosticArray()
        message.header.stamp = self._clock.now().to_msg()
        message.status = [status]
        self._diagnostics_pub.publish(message)


def _started_generator() -> TrajectoryGenerator:
    """Create the node, then keep the start-up heap out of the garbage collector's scans."""
    node = TrajectoryGenerator()
    # A full collection over everything imported (rclpy, numpy, scipy ...) takes tens of ms,
    # during which no setpoint goes out; frozen objects are not scanned again.
    gc.freeze()
    return node


def main(args: Optional[Sequence[str]] = None) -> int:
    """Entry point of the trajectory_generator executable; returns the exit status."""
    # The planner's replies are read on a thread of their own: hand the interpreter back to
    # the setpoint timer often (the default switch interval, 5 ms, would delay ticks).
    sys.setswitchinterval(2e-4)
    return run_node(_started_generator, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
