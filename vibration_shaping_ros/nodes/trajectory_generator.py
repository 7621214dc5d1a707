"""
trajectory_generator: goals in, shaped setpoints out.

Topics (names relative to the node's namespace):
  ~/goal               sensor_msgs/JointState in: target positions (a subset of the joints)
  ~/excitation_goal    sensor_msgs/JointState in: like ~/goal, for joints at rest only, each
                       planned once unshaped and time-optimal (see below); used to identify
                       the modes (`vibration-shaping tune`)
  joint_trajectory     trajectory_msgs/JointTrajectory out: one point per tick at rate_hz,
                       the planned motion sampled at header.stamp (time_from_start 0)
  ~/planned_trajectory trajectory_msgs/JointTrajectory out (transient local, depth 1): the
                       whole motion after each plan, sampled at rate_hz, for a
                       joint_trajectory_controller (plans that follow each other closely
                       are spaced out: see PLANNED_SPACING; a goal that arrives during a
                       build is planned first: see PLANNED_CHUNK)
  /diagnostics         diagnostic_msgs/DiagnosticArray out: ~1 Hz, and within
                       DIAGNOSTICS_MIN_INTERVAL after goals

Each joint has its own core ShapedMotion. A goal for a joint at rest is planned with the
current parameters and starts when its plan is ready (with synchronize_joints, the joints of
a batch planned from rest are stretched to end together); a goal for a moving joint replans that
motion (same filter chain, so the stream stays continuous and the cancelled modes stay
cancelled) from the instant the new plan takes over; new parameters therefore apply to a
joint's next goal from rest.

Excitation goals (~/excitation_goal) excite the modes as much as the limits allow, to measure
them: each joint of the goal is planned with a plain ruckig profile within its limits (no
smoothing, no shaper, not synchronised with other joints), whatever the profile and shaper
parameters say; its next goal is planned as usual again. Only joints at rest take one: a joint
that moves, or has a goal waiting to be planned, refuses the whole excitation goal with a
reason (log, /diagnostics, goals_rejected). A goal sent during an excitation replans it as any
motion is replanned (its filter chain: none).

Goals are coalesced: the goal callback only validates a goal (cheap) and stores it as the
pending goal of its joints (the latest goal of a joint wins). A planner thread plans whatever
is pending, one batch at a time, while the executor goes on streaming. A replan takes over at
an instant a little ahead (`lookahead`, about twice the recent planning time): until then the
stream samples the previous motion, which the replanned one continues exactly. A plan that is
ready too late (the stream already sampled its instant) is dropped and its goals are planned
again with a longer look-ahead. The planner rests between batches (PLANNING_REST) so that a
storm of goals cannot starve the stream of the interpreter.

Time: the motions are planned on a local axis, seconds since the clock reading at start-up
(`time_origin_ns`; `stamp_time` converts a stamp), so that every instant is resolved to far
below a nanosecond. Published stamps are the clock's own readings.
"""
from __future__ import annotations

import gc
import math
import sys
import threading
from time import monotonic
import traceback
from typing import Callable, Collection, Dict, List, Mapping, Optional, Sequence, Tuple

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time as RosTime
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.shaped_motion import synchronized
from vibration_shaping_ros.nodes.parameters import (
    declare_generator_parameters,
    generator_config_from_node,
    generator_config_from_values,
    generator_parameter_names,
    GeneratorConfig,
    ParameterError,
    ParameterGuard,
)
from vibration_shaping_ros.nodes.runtime import run_node, seconds_to_duration, stamp_to_ns

NODE_NAME = 'trajectory_generator'
DIAGNOSTICS_PERIOD = 1.0  # s
DIAGNOSTICS_MIN_INTERVAL = 0.05  # s: diagnostics after goals, at most this often
REJECTION_LOG_THROTTLE = 1.0  # s
GOAL_LOG_THROTTLE = 1.0  # s
LOOKAHEAD_INITIAL = 0.02  # s
LOOKAHEAD_MAX = 0.5  # s
LOOKAHEAD_FACTOR = 2.0  # look-ahead / the last planning time
LOOKAHEAD_DECAY = 0.9  # per plan, down to LOOKAHEAD_FACTOR x the planning time
PLANNER_JOIN_TIMEOUT = 5.0  # s
#: After planning for t seconds the planner thread rests PLANNING_REST * t (at most
#: PLANNING_REST_MAX): both threads share one interpreter, the stream must keep its share.
PLANNING_REST = 0.5
PLANNING_REST_MAX = 0.1  # s
#: A ~/planned_trajectory that took t seconds to build is followed by the next one no sooner
#: than PLANNED_SPACING * t later (plans in between are published together, as one).
PLANNED_SPACING = 3.0
#: Points of ~/planned_trajectory built between two looks for a waiting goal: a goal that
#: arrives during a build interrupts it (the plan is rebuilt after the goal, from the newer
#: motions), unless the plan has been wanted for PLANNED_MAX_DEFER s already.
PLANNED_CHUNK = 200
PLANNED_MAX_DEFER = 0.5  # s
_ZERO = 1e-12  # |velocity| below which the final planned point is exactly at rest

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


def evaluate_schedule(schedule: Sequence[object], times: np.ndarray) -> np.ndarray:
    """Evaluate a joint's schedule at `times`, each motion from its valid_from on: (4, n)."""
    times = np.asarray(times, dtype=float)
    if len(schedule) == 1:
        return schedule[0].evaluate(times)
    which = np.searchsorted([motion.valid_from for motion in schedule[1:]], times,
                            side='right')
    values = np.empty((4, len(times)))
    for index in np.unique(which):
        chosen = which == index
        values[:, chosen] = schedule[index].evaluate(times[chosen])
    return values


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

        # Shared by the executor (goals, ticks, diagnostics) and the planner thread.
        self._lock = threading.Lock()
        self._goal_ready = threading.Condition(self._lock)
        # Motions live on a local time axis: seconds since this clock reading (integer ns).
        # Near zero a double resolves far below a nanosecond, where absolute clock seconds
        # (~1.8e9) are only 0.24 us apart: limit checks and samples stay exact to rounding.
        self._time_origin_ns: int = self.get_clock().now().nanoseconds
        now = self._now()
        # Per joint, the motions by valid_from: the first is in effect, each later one takes
        # over at its valid_from (a replan waiting for its instant). The tick drops the past.
        self._schedules: Dict[str, List[object]] = {
            name: [self._config.planners[name].hold(position, now)]
            for name, position in zip(self._names, self._config.initial_positions)}
        self._motion_generation = {name: self._generation for name in self._names}
        self._reported_stale = -1
        self._pending: Dict[str, Tuple[float, int]] = {}  # joint -> (position, goal serial)
        self._planning: Tuple[str, ...] = ()  # joints of the batch the planner works on
        self._excitations: Dict[str, int] = {}  # joint -> serial of its excitation goal
        self._pending_goals = 0  # valid goals received since the planner last took them
        self._goal_serial = 0
        self._last_sample = -math.inf  # the latest instant the stream sampled
        self._lookahead = LOOKAHEAD_INITIAL
        self._stopping = False
        self._stopped = threading.Event()  # set with _stopping: ends the planner's rests

        self._goals_accepted = 0  # planned (wholly or for the joints no later goal took)
        self._goals_superseded = 0  # valid, but every joint taken by a later goal first
        self._goals_rejected = 0
        self._plans_late = 0
        self._replans_failed = 0  # replans the core refused (their goals were tried again)
        self._last_rejection: Optional[str] = None
        self._last_goal_time: Optional[float] = None
        self._planned_duration = 0.0
        self._planned_end = now
        self._diagnostics_due = False
        self._rejection_log_next = -math.inf  # monotonic instant of the next rejection log
        self._rejections_unlogged = 0
        self._planned_due = False  # a plan is not yet in ~/planned_trajectory
        self._planned_next = -math.inf  # monotonic instant of the next ~/planned_trajectory
        self._planned_wanted: Optional[float] = None  # monotonic instant a plan became wanted

        self._setpoint_pub = self.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self._setpoint = JointTrajectory(joint_names=list(self._names), points=[
            JointTrajectoryPoint(time_from_start=Duration())])  # refilled by every tick
        self._planned_pub = self.create_publisher(JointTrajectory, '~/planned_trajectory',
                                                  PLANNED_TRAJECTORY_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._goal_sub = self.create_subscription(JointState, '~/goal', self._on_goal, 10)
        self._excitation_sub = self.create_subscription(JointState, '~/excitation_goal',
                                                        self._on_excitation_goal, 10)
        self._timer = self.create_timer(1.0 / self._config.rate_hz, self._on_tick)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._diagnostics_due_timer = self.create_timer(DIAGNOSTICS_MIN_INTERVAL,
                                                        self._publish_due_diagnostics)
        self._planner = threading.Thread(target=self._planner_loop, daemon=True,
                                         name=f'{NODE_NAME}_planner')
        self._planner.start()
        self.get_logger().info(f'{len(self._names)} joint(s) {", ".join(self._names)}: '
                               f'{self._config.describe()}')

    def destroy_node(self) -> None:
        """Stop the planner thread (after the plan in progress), then destroy the node."""
        planner = getattr(self, '_planner', None)
        if planner is not None:
            with self._goal_ready:
                self._stopping = True
                self._goal_ready.notify_all()
            self._stopped.set()
            if planner is not threading.current_thread():
                planner.join(timeout=PLANNER_JOIN_TIMEOUT)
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
        return self.time_of(self.get_clock().now().nanoseconds)

    @property
    def config(self) -> GeneratorConfig:
        """Return the configuration the next goal from rest is planned with."""
        return self._config

    @property
    def motions(self) -> Dict[str, object]:
        """
        Return the latest core motion of each joint (a new mapping).

        A replanned motion takes over from the previous one at its valid_from, which may
        still be a few milliseconds ahead.
        """
        with self._lock:
            return {name: schedule[-1] for name, schedule in self._schedules.items()}

    def _moving(self, now: float) -> List[str]:
        motions = self.motions
        return [name for name in self._names if now < motions[name].end_time]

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
        """Validate a goal and make it the pending goal of its joints (the planner plans)."""
        try:
            goal = parse_goal(message, self._config)
        except GoalRejected as error:
            self._reject(str(error))
            return
        with self._goal_ready:
            self._goal_serial += 1
            self._pending.update((name, (position, self._goal_serial))
                                 for name, position in goal.items())
            self._pending_goals += 1
            self._goal_ready.notify()

    def _on_excitation_goal(self, message: JointState) -> None:
        """Validate an excitation goal (joints at rest only) and make it pending, unshaped."""
        try:
            goal = parse_goal(message, self._config)
        except GoalRejected as error:
            self._reject(f'excitation goal: {error}')
            return
        now = self._now()
        with self._goal_ready:
            busy = [name for name in goal if name in self._pending or name in self._planning
                    or now < self._schedules[name][-1].end_time]
            if not busy:
                self._goal_serial += 1
                for name, position in goal.items():
                    self._pending[name] = (position, self._goal_serial)
                    self._excitations[name] = self._goal_serial
                self._pending_goals += 1
                self._goal_ready.notify()
        if busy:
            self._reject(f'excitation goal: {", ".join(busy)} not at rest (an excitation '
                         'starts from rest only)')

    def _planner_loop(self) -> None:
        """Plan the pending goals, one batch at a time, until the node is destroyed."""
        while True:
            with self._goal_ready:
                while True:
                    if self._stopping:
                        return
                    wait = self._planned_next - monotonic() if self._planned_due else None
                    if (wait is not None and wait <= 0.0) or self._pending:
                        break
                    self._goal_ready.wait(wait)
                if (wait is not None and wait <= 0.0
                        and (not self._pending or self._planned_overdue())):
                    pending, count = None, 0  # the planned trajectory (goals first, unless late)
                else:
                    pending, self._pending = self._pending, {}
                    count, self._pending_goals = self._pending_goals, 0
                    self._planning = tuple(pending)
            if pending is None:
                self._publish_planned(self.get_clock().now())
                continue
            began = monotonic()
            try:
                planned = self._plan_pending(pending, count)
                planning = monotonic() - began
                if planned is not None:
                    self._publish_planned(*planned)  # stamped at the instant of the plan
            except Exception:  # a bug must not end the planning of later goals
                planning = monotonic() - began
                self._reject('internal error while planning', count)
                self.get_logger().error(f'planning failed:\n{traceback.format_exc()}')
            with self._lock:
                self._planning = ()
            # (the rest follows the planning time: building ~/planned_trajectory yields to goals)
            self._stopped.wait(min(PLANNING_REST_MAX, PLANNING_REST * planning))

    def _planned_overdue(self) -> bool:
        """Whether the wanted ~/planned_trajectory waited PLANNED_MAX_DEFER (lock held)."""
        return (self._planned_wanted is not None
                and monotonic() - self._planned_wanted >= PLANNED_MAX_DEFER)

    def _planned_interrupted(self) -> bool:
        """Whether a waiting goal should interrupt the ~/planned_trajectory being built."""
        with self._lock:
            return bool(self._pending) and not self._planned_overdue()

    def _publish_planned(self, stamp: RosTime,
                         schedules: Optional[Mapping[str, List[object]]] = None) -> None:
        """Build ~/planned_trajectory from `stamp` on and publish it (planner thread)."""
        began = monotonic()
        with self._lock:
            self._planned_due = False
            if self._planned_wanted is None:
                self._planned_wanted = began
        message = self.planned_trajectory(stamp, schedules, self._planned_interrupted)
        if message is None:  # a goal is waiting: plan it first, then this again
            with self._lock:
                self._planned_due = True
            return
        with self._lock:
            publish = not self._stopping and self.context.ok()
        if publish:
            self._planned_pub.publish(message)
        ended = monotonic()
        with self._lock:
            self._planned_next = ended + PLANNED_SPACING * (ended - began)
            self._planned_wanted = None

    def _plan_pending(self, pending: Mapping[str, Tuple[float, int]], count: int
                      ) -> Optional[Tuple[RosTime, Dict[str, List[object]]]]:
        """
        Plan the pending goal of each joint in `pending`; commit the motions if in time.

        Return (stamp, schedules) when ~/planned_trajectory is to be published now, else None.
        """
        goal = {name: position for name, (position, _) in pending.items()}
        serials = {serial for _, serial in pending.values()}  # the goals these come from
        config = self._config
        start = self._now()
        with self._lock:
            bases = {name: self._schedules[name][-1] for name in goal}
            lookahead = self._lookahead
            excited = {name for name, (_, serial) in pending.items()
                       if self._excitations.get(name) == serial}
        try:
            motions, fresh, failed = self._plan(goal, bases, start, start + lookahead, config,
                                                excited)
        except GoalRejected as error:
            self._reject(str(error), len(serials), superseded=count - len(serials))
            return None
        for motion in motions.values():
            motion.sampler  # built here, off the stream's thread (a delayed copy shifts it)
        for name, reason in failed.items():
            self.get_logger().warning(f'{name}: replan to {goal[name]:.6g} failed ({reason}); '
                                      'trying again', throttle_duration_sec=GOAL_LOG_THROTTLE)
        # The `count` goals taken: those of which a joint is planned now are accepted; those
        # all of whose joints failed to replan stay pending; the others were superseded.
        planned = {serial for name, (_, serial) in pending.items() if name in motions}
        with self._lock:
            stamp = self.get_clock().now()
            ready = self.time_of(stamp.nanoseconds)
            elapsed = max(0.0, ready - start)
            late = any(name not in fresh and motion.valid_from <= self._last_sample
                       for name, motion in motions.items())
            retry = pending if late else {name: pending[name] for name in failed}
            for name, item in retry.items():
                self._pending.setdefault(name, item)  # a newer goal for the joint wins
            if late:
                # Too late: the stream has sampled the previous motion past the instant a
                # replan takes over. Plan again (unless newer goals came) with more margin.
                self._plans_late += 1
                self._lookahead = min(LOOKAHEAD_MAX, max(2.0 * lookahead,
                                                         LOOKAHEAD_FACTOR * elapsed))
                self._pending_goals += count
                return None
            self._replans_failed += len(failed)
            self._pending_goals += len(serials - planned)
            self._goals_superseded += count - len(serials)
            if not motions:
                return None
            self._lookahead = min(LOOKAHEAD_MAX, max(2.0 / config.rate_hz,
                                                     LOOKAHEAD_DECAY * lookahead,
                                                     LOOKAHEAD_FACTOR * elapsed))
            for name, motion in motions.items():
                self._excitations.pop(name, None)  # done, or superseded by this goal
                schedule = self._schedules[name]
                if name in fresh:
                    # At rest, it starts when its plan is ready: no part of it is skipped.
                    schedule[:] = [motion.delayed(elapsed)]
                else:
                    # valid_from >= the base's (the core replans no earlier): replace the
                    # base if it has not taken over yet, else follow it.
                    while len(schedule) > 1 and schedule[-1].valid_from >= motion.valid_from:
                        schedule.pop()
                    schedule.append(motion)
            self._goals_accepted += len(planned)
            self._last_rejection = None
            self._last_goal_time = ready  # the instant the new motions are in place
            self._planned_end = max(schedule[-1].end_time
                                    for schedule in self._schedules.values())
            self._planned_duration = max(0.0, self._planned_end - ready)
            schedules = {name: list(schedule) for name, schedule in self._schedules.items()}
            self._diagnostics_due = True
        self.get_logger().info(
            'goal ' + ', '.join(f'{name}={goal[name]:.6g}'
                                + (' (excitation, unshaped)' if name in excited else '')
                                for name in motions)
            + f': {self._planned_duration:.3f} s'
            + (f' ({count - len(serials)} goal(s) superseded)' if count > len(serials) else ''),
            throttle_duration_sec=GOAL_LOG_THROTTLE)
        if monotonic() >= self._planned_next:
            return stamp, schedules
        with self._lock:
            self._planned_due = True  # from the then current instant, when its turn comes
            if self._planned_wanted is None:
                self._planned_wanted = monotonic()
        return None

    def _plan(self, goal: Mapping[str, float], bases: Mapping[str, object], now: float,
              replan_at: float, config: GeneratorConfig, excited: Collection[str] = ()
              ) -> Tuple[Dict[str, object], List[str], Dict[str, str]]:
        """
        Plan the joints of `goal`: new motions, joints planned from rest, failed replans.

        A joint at rest at `now` is planned from rest at `now` (the caller delays it to the
        instant its plan is ready; with synchronize_joints, the joints planned from rest end
        together); a moving one is replanned from `replan_at`. The joints in `excited` (at
        rest: the excitation goal's check) are planned unshaped, ruckig within their limits,
        and never synchronised. A failed plan
        from rest rejects the goal (GoalRejected); a failed replan (joint -> why) is left to a
        later batch: in exact arithmetic the core always finds one, at the latest from rest,
        but far from t = 0 its limit checks can fail by rounding. The caller commits the
        motions only if every joint at rest planned.
        """
        motions = {}
        fresh = []
        stale = []
        failed = {}
        for name, position in goal.items():
            motion = bases[name]
            if now >= motion.end_time:
                planner = (MotionPlanner('ruckig', config.joint(name).limits)
                           if name in excited else config.planners[name])
                try:
                    motions[name] = planner.plan(motion.goal, position, now)
                except (ValueError, RuntimeError) as error:
                    raise GoalRejected(f'{name}: cannot plan to {position:.6g}: '
                                       f'{error}') from None
                fresh.append(name)
                continue
            try:
                motions[name] = motion.replanned(replan_at, position)
            except (ValueError, RuntimeError) as error:
                failed[name] = str(error)
                continue
            if self._motion_generation[name] != self._generation:
                stale.append(name)
        together = [name for name in fresh if name not in excited]
        if config.synchronize_joints and len(together) > 1:
            # from rest together: they all end with the slowest (and start together later)
            motions.update(zip(together, synchronized([motions[name] for name in together])))
        self._motion_generation.update({name: self._generation for name in fresh})
        if stale and self._reported_stale != self._generation:
            self._reported_stale = self._generation
            self.get_logger().info(f'{", ".join(stale)} replanned while moving: the new '
                                   'parameters apply to the next goal from rest')
        return motions, fresh, failed

    def _reject(self, reason: str, goals: int = 1, superseded: int = 0) -> None:
        with self._lock:
            self._goals_rejected += goals
            self._goals_superseded += superseded
            self._last_rejection = reason
            self._diagnostics_due = True
            # Throttled by hand: rclpy's throttled logging costs more than the check itself.
            now = monotonic()
            log = now >= self._rejection_log_next
            if log:
                self._rejection_log_next = now + REJECTION_LOG_THROTTLE
                unlogged, self._rejections_unlogged = self._rejections_unlogged, 0
            else:
                self._rejections_unlogged += goals
        if log:
            more = f' ({unlogged} more rejected since the last message)' if unlogged else ''
            self.get_logger().warning(f'goal rejected: {reason}{more}')

    # ---- output -----------------------------------------------------------------------------

    def _on_tick(self) -> None:
        stamp = self.get_clock().now()
        time = self.time_of(stamp.nanoseconds)
        states = []
        with self._lock:
            self._last_sample = max(self._last_sample, time)
            for name in self._names:
                schedule = self._schedules[name]
                while len(schedule) > 1 and schedule[1].valid_from <= time:
                    del schedule[0]  # taken over for good: the first one is in effect
                states.append(schedule[0].state_at(time))
        positions, velocities, accelerations, _ = zip(*states)
        # One message, reused (publish serialises it at once): this runs rate_hz times a second.
        message = self._setpoint
        message.header.stamp = stamp.to_msg()
        point = message.points[0]
        point.positions = positions
        point.velocities = velocities
        point.accelerations = accelerations
        self._setpoint_pub.publish(message)

    def planned_trajectory(self, stamp: RosTime, motions: Optional[Mapping[str, object]] = None,
                           interrupt: Optional[Callable[[], bool]] = None
                           ) -> Optional[JointTrajectory]:
        """
        Sample every joint's motion from `stamp` until all rest, at rate_hz.

        If `interrupt` is given and returns True before the build or between two chunks of
        PLANNED_CHUNK points, the build stops and None is returned.

        `motions` maps each joint to a motion or to a schedule (motions by valid_from, each
        taking over at its valid_from); by default the node's current schedules. The first
        point is one period after `stamp` (header.stamp), the last one the first sample at or
        after the end of the motion, at rest: time_from_start strictly increases and the
        final velocity is zero, as a joint_trajectory_controller requires.
        """
        if interrupt is not None and interrupt():
            return None
        if motions is None:
            with self._lock:
                motions = {name: list(schedule) for name, schedule in self._schedules.items()}
        schedules = {name: entry if isinstance(entry, (list, tuple)) else [entry]
                     for name, entry in motions.items()}
        start = self.time_of(stamp.nanoseconds)
        period = 1.0 / self._config.rate_hz
        end = max(schedule[-1].end_time for schedule in schedules.values())
        count = max(1, math.ceil((end - start) / period - 1e-9))
        offsets = period * np.arange(1, count + 1)
        states = [evaluate_schedule(schedules[name], start + offsets) for name in self._names]
        message = JointTrajectory()
        message.header.stamp = stamp.to_msg()
        message.joint_names = list(self._names)
        positions = np.array([s[0] for s in states]).T
        velocities = np.array([s[1] for s in states]).T
        accelerations = np.array([s[2] for s in states]).T
        velocities[-1][np.abs(velocities[-1]) < _ZERO] = 0.0
        accelerations[-1][np.abs(accelerations[-1]) < _ZERO] = 0.0
        points = []
        for first in range(0, count, PLANNED_CHUNK):
            if first and interrupt is not None and interrupt():
                return None
            points += [JointTrajectoryPoint(
                positions=positions[k].tolist(), velocities=velocities[k].tolist(),
                accelerations=accelerations[k].tolist(),
                time_from_start=seconds_to_duration(offsets[k]))
                for k in range(first, min(count, first + PLANNED_CHUNK))]
        message.points = points
        return message

    def _publish_due_diagnostics(self) -> None:
        if self._diagnostics_due:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        now = self._now()
        moving = self._moving(now)
        with self._lock:
            self._diagnostics_due = False
            counts = (self._goals_accepted, self._goals_superseded, self._goals_rejected,
                      self._plans_late, self._replans_failed)
            rejection = self._last_rejection
            planned_duration, planned_end = self._planned_duration, self._planned_end
            lookahead = self._lookahead
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: motion'
        status.hardware_id = self.get_fully_qualified_name()
        if rejection is not None:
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
        ]
        values += [(f'planner.{name}', planner.describe())
                   for name, planner in config.planners.items()]
        status.values = [KeyValue(key=key, value=value) for key, value in values]
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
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
    # Goals are planned on a thread of their own: hand the interpreter back to the setpoint
    # timer often (the default switch interval, 5 ms, would delay ticks).
    sys.setswitchinterval(2e-4)
    return run_node(_started_generator, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
