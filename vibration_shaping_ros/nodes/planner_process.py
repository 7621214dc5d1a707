"""
The trajectory_generator's planner process: plans goals and builds ~/planned_trajectory.

The node streams from one process and plans in another, so that planning never waits for the
1 kHz stream nor the stream for planning (they would share one interpreter otherwise). This
module holds both ends and must not import rclpy: the child runs ``python -m
vibration_shaping_ros.nodes.planner_process FD PARENT_PID`` and imports only the core.

    stream process (the node)                       planner process (this module's main)
    goals -> pending -> PlanRequest  ------------>  PlanningService.plan
                        (work items, each with      (plan from rest, or replan the base)
                         its joint's base motion)
    schedules  <- commit <- PlanReply  <---------   PlannedMotion: the core motion pickled
                                                    + its SampleTable (plain floats)
    tick: SampleTable.state, publish bytes
    ~/planned_trajectory <- BuildReply <---------   PlanningService.build (numpy + CDR)
                        BuildRequest  ----------->  (schedules of every joint; a plan from
                                                    rest is built ahead while its reply
                                                    travels: build_ahead)
    diagnostics <- PathDeviation  <-------------   (when idle: the built path's deviation)

The channel is one socket pair carrying pickled messages (multiprocessing.connection). What
crosses is small: a motion is its reference (a piecewise polynomial), its filter parameters
and shaper impulses, and a table of Taylor data per interval. The planner keeps no state but
its Setup (planners by generation) and a cache of decoded motions, so a restarted planner
needs nothing but the current Setup. It exits when the socket closes (the node ended, even by
SIGKILL) or when its parent changes (checked every PARENT_CHECK_S), so it never outlives the
node; it runs in a session of its own, so a terminal's Ctrl-C reaches the node only, which
then closes the socket; and at a lower priority (PLANNER_NICE), so that where both want a
core the stream gets it. Its garbage collector runs between requests only (IdleCollector).

PlannerProcess (the node's side) starts the child, sends messages, receives the replies on a
thread of its own, and supervises it: a child that exits, or leaves a request unanswered for
`timeout` s, is killed and restarted (after RESTART_PAUSE_S, doubling while it keeps failing).
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field, replace
from functools import cached_property
import gc
import math
from multiprocessing.connection import Connection
import os
import pickle
import socket
import subprocess
import sys
import threading
import time
import traceback
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from vibration_shaping_ros.core.controller_points import controller_points, ControllerPoints
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.sampler import SampleTable
from vibration_shaping_ros.core.shaped_motion import sample_tables, ShapedMotion, synchronized
from vibration_shaping_ros.core.synchronization import (check_phase, phase_planned,
                                                        phase_replanned,
                                                        points_path_deviation)
from vibration_shaping_ros.core.trajectory_shaping import (JointModel, JointTrajectory,
                                                           shape_trajectory, ShapedTrajectory)
from vibration_shaping_ros.nodes.affinity import pin_process
from vibration_shaping_ros.nodes.trajectory_cdr import encode_joint_trajectory, stamp_into

PARENT_CHECK_S = 0.5
#: The planner process runs this much nicer than the node (os.nice): where the two compete for
#: a core, the stream's timer wins (a long plan, profile auto's, takes a core for seconds).
PLANNER_NICE = 10
RESTART_PAUSE_S = 0.5  # before a restart after a fault; doubled while faults follow quickly
RESTART_PAUSE_MAX_S = 8.0
STOP_TIMEOUT_S = 3.0  # the child has this long to exit once its socket is closed
START_TIMEOUT_S = 60.0  # how long a Setup may take (imports after a start, auto's designs)
DECODED_CACHE = 256  # decoded motions kept by the planner process
PATH_SAMPLES = 16  # instants per segment of a built trajectory its path deviation is taken at
#: s without a message before the planner computes the path deviation of what it built: not
#: while the node publishes the trajectory and its subscribers take it (2 cores are shared).
FOLLOW_UP_IDLE_S = 0.02
#: s (motion time) since the previous PlanRequest for a plan's trajectory to be built ahead:
#: while goals keep coming the planner keeps itself for plans (their builds wait anyway).
AHEAD_QUIET_S = 0.05
AHEAD_TOLERANCE_S = 1e-9  # how far the stream's start may be from the plan's now + delay
#: Tracked allocations (gc.get_count) past which serve collects even without a quiet spell.
GC_BACKLOG = 200_000
GC_FULL_EVERY = 10  # the planner's collections of every generation: one in this many


# ---------------------------------------------------------------------------------------------
# messages


@dataclass(frozen=True)
class Setup:
    """What the planner plans with: sent at start-up, after a restart, on parameter changes."""

    generation: int
    joint_names: Tuple[str, ...]
    planners: Mapping[str, object]  # joint -> parameters.GeneratorConfig.planners
    synchronization: str = 'none'  # core/synchronization.SYNCHRONIZATIONS
    cpus: Tuple[int, ...] = ()  # the CPUs the planner runs on (empty: as it started)


@dataclass(frozen=True)
class Ready:
    """The planner has the Setup of `generation` and waits for requests."""

    generation: int
    pid: int


@dataclass(frozen=True)
class MotionRef:
    """A motion as the stream holds it: the pickled core motion, started `delay` s later."""

    payload: bytes
    delay: float = 0.0


@dataclass(frozen=True)
class WorkItem:
    """
    One joint's work in a PlanRequest.

    kind 'goal': to `goal` from the joint's motion `base` (its latest): from rest if `base`
    has ended at the request's `now`, else replanned from the request's `replan_at`. Kind
    'excitation': the same, but planned from rest with plain ruckig within the joint's limits
    (no smoothing, no shaper, never synchronised), whatever the Setup's planner. Kind
    'trajectory': the joint follows the request's trajectory (shaped from rest; `goal` is its
    last position).
    """

    joint: str
    base: MotionRef
    goal: float
    kind: str = 'goal'


@dataclass(frozen=True)
class PlanRequest:
    """
    A batch of work items, planned with the Setup of `generation` (motion times, s).

    `trajectory`: the given trajectory (core/trajectory_shaping.py) that the items of kind
    'trajectory' follow, every joint of the Setup. `scheduling`: the latest motion of each
    joint whose position schedules another joint's modes (its motion planned in this batch,
    if any, replaces it).
    """

    serial: int
    generation: int
    now: float
    replan_at: float
    items: Tuple[WorkItem, ...]
    trajectory: Optional[JointTrajectory] = None
    scheduling: Mapping[str, MotionRef] = field(default_factory=dict)


@dataclass(frozen=True)
class PlannedMotion:
    """
    A planned motion as it crosses to the stream: pickled, with its SampleTable.

    The times are the motion's own (s, the node's motion time axis); `delayed` starts it
    later without decoding it. `from_rest` tells a plan from rest from a replan.
    """

    payload: bytes
    table: SampleTable
    start_time: float
    valid_from: float
    end_time: float
    goal: float
    from_rest: bool
    delay: float = 0.0

    @classmethod
    def of(cls, motion: ShapedMotion, from_rest: bool,
           table: Optional[SampleTable] = None) -> 'PlannedMotion':
        """Encode `motion` with its `table` (default: computed now; the stream never evaluates)."""
        table = table if table is not None else motion.sampler.table()
        clean = replace(motion)  # without the cached filter state and sampler
        return cls(pickle.dumps(clean, pickle.HIGHEST_PROTOCOL), table,
                   float(motion.start_time), float(motion.valid_from), float(motion.end_time),
                   float(motion.goal), from_rest)

    @property
    def ref(self) -> MotionRef:
        """Return what a request carries of this motion."""
        return MotionRef(self.payload, self.delay)

    def delayed(self, delay: float) -> 'PlannedMotion':
        """Return the same motion started `delay` s later (only valid from rest)."""
        return replace(self, table=self.table.shifted(delay),
                       start_time=self.start_time + delay, valid_from=self.valid_from + delay,
                       end_time=self.end_time + delay, delay=self.delay + delay)

    @cached_property
    def motion(self) -> ShapedMotion:
        """Return the core motion, decoded (numpy: not for the stream's hot path)."""
        return decode(self.ref)


@dataclass(frozen=True)
class PlanReply:
    """
    The outcome of a PlanRequest.

    `motions` by joint; `failed`: joints whose replan the core refused (why), to be tried
    again; `rejected`: why the batch was refused (a plan from rest failed: nothing planned);
    `error`: an internal error (traceback), nothing planned. `synchronization`: how the
    batch's joints were planned together ('none', 'time' or 'phase'; `note` says why a phase
    batch fell back to time; 'trajectory' for a batch that follows a given trajectory).
    `shaped`: for a batch with a trajectory, (its time scale, the largest joint-space distance
    of the shaped path from the input's, the joining transition's duration)
    (trajectory_shaping.ShapedTrajectory).
    """

    serial: int
    motions: Mapping[str, PlannedMotion] = field(default_factory=dict)
    failed: Mapping[str, str] = field(default_factory=dict)
    rejected: Optional[str] = None
    error: Optional[str] = None
    seconds: float = 0.0  # planning time in the planner process
    synchronization: str = 'none'
    note: str = ''
    shaped: Optional[Tuple[float, float, float]] = None


@dataclass(frozen=True)
class BuildRequest:
    """Build ~/planned_trajectory from `start` (motion time of `stamp_ns`) on."""

    serial: int
    stamp_ns: int
    start: float
    schedules: Mapping[str, Tuple[MotionRef, ...]]  # joint -> its motions by valid_from


@dataclass(frozen=True)
class BuildReply:
    """
    The serialized trajectory_msgs/JointTrajectory, or the error that prevented it.

    `points` is its number of points, `degree` the controller's interpolation of them (5
    quintic, 3 cubic), `relative_error` the bound on how far that interpolation may be from
    the motion (position relative to the range of motion, velocity, acceleration and jerk to
    their limits; largest over the joints). Its path deviation follows in a PathDeviation.
    `ahead`: the points were built ahead, right after the plan (PlanningService.build_ahead).
    """

    serial: int
    data: Optional[bytes] = None
    error: Optional[str] = None
    seconds: float = 0.0
    points: int = 0
    degree: int = 0
    relative_error: Tuple[float, ...] = ()
    ahead: bool = False


@dataclass(frozen=True)
class PathDeviation:
    """
    The path deviation of the trajectory of BuildReply `serial`, sent after it when idle.

    `path_deviation`: the largest joint-space distance (joint units) of the controller's
    interpolation from the straight line between the first and the last point (at the points
    and PATH_SAMPLES instants per segment between them). Computed apart from the build, which
    it would slow by a fifth, because only diagnostics need it.
    """

    serial: int
    path_deviation: float


# ---------------------------------------------------------------------------------------------
# the planner's work


def decode(ref: MotionRef) -> ShapedMotion:
    """Return the core motion of `ref`."""
    motion = pickle.loads(ref.payload)
    return motion.delayed(ref.delay) if ref.delay else motion


class PlanningService:
    """The planner process's work, without the process (so that tests can call it directly)."""

    def __init__(self) -> None:
        self._setup: Optional[Setup] = None
        self._decoded: 'OrderedDict[MotionRef, ShapedMotion]' = OrderedDict()
        self._built: Optional[Tuple[int, ControllerPoints]] = None  # (serial, points)
        self._served: Dict[str, Tuple[MotionRef, ...]] = {}  # the schedules of the last build
        self._last_plan = -math.inf  # `now` of the last PlanRequest
        self._candidate: Optional[Tuple[float, Dict[str, MotionRef]]] = None  # to build ahead
        # (now, the plan's joints, every joint's schedule, (points, message, error bound)) of a
        # build ahead (its message stamped 0)
        self._ahead: Optional[Tuple[float, frozenset, Dict[str, Tuple[MotionRef, ...]],
                                    Tuple[ControllerPoints, bytearray, Tuple[float, ...]]]] = None

    def handle(self, message: object) -> object:
        """Return the reply to one message."""
        if isinstance(message, Setup):
            return self.configure(message)
        if isinstance(message, PlanRequest):
            return self.plan(message)
        if isinstance(message, BuildRequest):
            return self.build(message)
        raise TypeError(f'unexpected message {type(message).__name__}')

    def configure(self, setup: Setup) -> Ready:
        """Plan with `setup` from now on; prepare its planners (auto designs its shapers)."""
        for planner in setup.planners.values():
            prepare = getattr(planner, 'prepare', None)
            if prepare is not None:
                prepare()
        pin_process(setup.cpus)
        self._setup = setup
        return Ready(setup.generation, os.getpid())

    def _motion(self, ref: MotionRef) -> ShapedMotion:
        """
        Decode `ref`, or take it from the cache of decoded (and planned) motions.

        A motion planned here and started later by the stream (a delay) is the cached one
        delayed: it shares the Taylor data its table was computed from, which a build of
        ~/planned_trajectory would otherwise compute again.
        """
        motion = self._decoded.get(ref)
        if motion is None:
            planned = self._decoded.get(MotionRef(ref.payload)) if ref.delay else None
            motion = planned.delayed(ref.delay) if planned is not None else decode(ref)
            self._keep(ref, motion)
        else:
            self._decoded.move_to_end(ref)
        return motion

    def _keep(self, ref: MotionRef, motion: ShapedMotion) -> None:
        """Cache `motion` as the decoding of `ref` (the oldest entries leave first)."""
        self._decoded[ref] = motion
        if len(self._decoded) > DECODED_CACHE:
            self._decoded.popitem(last=False)

    def plan(self, request: PlanRequest) -> PlanReply:
        """
        Plan every work item; a failed plan from rest rejects the batch.

        A failed replan is reported in `failed` (the stream tries it again): in exact
        arithmetic the core always finds one, at the latest from rest, but far from t = 0 its
        limit checks can fail by rounding. The goals of a batch are synchronised as the
        Setup says (core/synchronization.py): 'time' stretches the joints planned from rest
        to end together; 'phase' plans two or more goals as one motion on the straight line,
        from rest, or from a moving phase motion when the goals lie on its line, and falls
        back to 'time' otherwise (the reply's note says why). Excitations are never
        synchronised.
        """
        began = time.perf_counter()
        try:
            setup = self._setup
            if setup is None or setup.generation != request.generation:
                raise RuntimeError(f'request of generation {request.generation}, setup '
                                   f'{None if setup is None else setup.generation}')
            for item in request.items:
                if item.kind not in ('goal', 'excitation', 'trajectory'):
                    raise ValueError(f'unknown work item kind {item.kind!r}')
            bases = {item.joint: self._motion(item.base) for item in request.items}
            goals = [item for item in request.items if item.kind == 'goal']
            synchronization, note, shaped = setup.synchronization, '', None
            motions: Dict[str, ShapedMotion] = {}
            if request.trajectory is not None:
                try:
                    result = self._shape(request, bases)
                except ValueError as error:
                    return PlanReply(request.serial, rejected=f'trajectory refused: {error}',
                                     seconds=time.perf_counter() - began)
                motions.update(zip(result.joint_names, result.motions))
                shaped = (result.time_scale, result.path_deviation,
                          result.transition_duration)
                synchronization = 'trajectory'
            if synchronization == 'phase' and len(goals) > 1:
                names = [item.joint for item in goals]
                targets = [item.goal for item in goals]
                if all(request.now >= bases[name].end_time for name in names):
                    try:
                        motions.update(zip(names, phase_planned(
                            [setup.planners[name] for name in names],
                            [bases[name].goal for name in names], targets, request.now)))
                    except (ValueError, RuntimeError) as error:
                        return PlanReply(request.serial,
                                         rejected=f'{", ".join(names)}: cannot plan to '
                                                  f'{", ".join(f"{g:.6g}" for g in targets)} '
                                                  f'in phase: {error}',
                                         seconds=time.perf_counter() - began)
                else:
                    replanned, why = phase_replanned([bases[name] for name in names],
                                                     request.replan_at, targets)
                    if replanned is None:
                        synchronization, note = 'time', f'phase not kept ({why}): time'
                    else:
                        motions.update(zip(names, replanned))
            elif synchronization == 'phase':
                synchronization = 'none'  # one joint: nothing to synchronise
            fresh: List[str] = [name for name in motions if request.now >= bases[name].end_time]
            together: List[str] = []  # planned from rest, goals (not excitations)
            failed: Dict[str, str] = {}
            for item in _scheduling_first(request.items, setup.planners):
                if item.joint in motions:
                    continue
                base = bases[item.joint]
                if request.now >= base.end_time:
                    planner = setup.planners[item.joint]
                    if item.kind == 'excitation':
                        planner = MotionPlanner('ruckig', planner.limits)
                    else:
                        together.append(item.joint)
                        planner = self._following(planner, request, motions, bases)
                    try:
                        motions[item.joint] = planner.plan(base.goal, item.goal, request.now)
                    except (ValueError, RuntimeError) as error:
                        return PlanReply(request.serial,
                                         rejected=f'{item.joint}: cannot plan to '
                                                  f'{item.goal:.6g}: {error}',
                                         seconds=time.perf_counter() - began)
                    fresh.append(item.joint)
                    continue
                try:
                    motions[item.joint] = base.replanned(request.replan_at, item.goal)
                except (ValueError, RuntimeError) as error:
                    failed[item.joint] = str(error)
            if synchronization == 'time' and len(together) > 1:
                motions.update(zip(together,
                                   synchronized([motions[name] for name in together])))
            tables = sample_tables(list(motions.values()))  # (together: a fraction of the cost)
            planned = {name: PlannedMotion.of(motion, name in fresh, table)
                       for (name, motion), table in zip(motions.items(), tables)}
            for name, motion in motions.items():
                self._keep(planned[name].ref, motion)
        except Exception:  # a bug must not end the planner: the stream reports it
            return PlanReply(request.serial, error=traceback.format_exc(),
                             seconds=time.perf_counter() - began)
        quiet, self._last_plan = request.now - self._last_plan >= AHEAD_QUIET_S, request.now
        self._candidate, self._ahead = None, None
        if quiet and planned and not failed and all(m.from_rest for m in planned.values()):
            self._candidate = request.now, {name: m.ref for name, m in planned.items()}
        return PlanReply(request.serial, planned, failed, seconds=time.perf_counter() - began,
                         synchronization=synchronization, note=note, shaped=shaped)

    def _following(self, planner: object, request: PlanRequest,
                   motions: Mapping[str, ShapedMotion], bases: Mapping[str, ShapedMotion]
                   ) -> object:
        """Return `planner` given the motion of its scheduling joint, if it needs one."""
        joint = getattr(planner, 'scheduling_joint', None)
        if joint is None:
            return planner
        if joint in motions:
            return planner.following(motions[joint])
        if joint in bases:
            return planner.following(bases[joint])
        return planner.following(self._motion(request.scheduling[joint]))

    def _shape(self, request: PlanRequest, bases: Mapping[str, ShapedMotion]
               ) -> ShapedTrajectory:
        """
        Shape the request's trajectory from the joints' rest, with the Setup's method.

        One common filter chain for every joint (trajectory_shaping: it keeps the path's
        timing across joints), holding every mode of every joint: at most MAX_PHASE_IMPULSES
        shaper impulses, as for phase goals. Raises ValueError (TrajectoryRefused) with why.
        """
        setup = self._setup
        names = setup.joint_names
        planners = [setup.planners[name] for name in names]
        if not all(isinstance(planner, MotionPlanner) for planner in planners):
            raise ValueError('profile auto and frequency schedules do not shape trajectories: '
                             'choose a profile, without a schedule')
        check_phase(planners)
        moving = [name for name in names if request.now < bases[name].end_time]
        if moving:
            raise ValueError(f'{", ".join(moving)} moving: a trajectory is shaped from rest')
        joints = [JointModel(name, planner.limits, planner.modes)
                  for name, planner in zip(names, planners)]
        return shape_trajectory(request.trajectory, joints, planners[0].method,
                                [(bases[name].goal, 0.0, 0.0) for name in names],
                                start_time=request.now, periods=planners[0].periods or 1,
                                vtol=planners[0].vtol)

    def build(self, request: BuildRequest) -> BuildReply:
        """
        Encode ~/planned_trajectory: the controller points of every joint's schedule.

        The points (core/controller_points) are placed so that a joint_trajectory_controller's
        interpolation of them is the motion, within their error bound, from the first point at
        the stamp (time_from_start 0) until every joint rests.
        """
        began = time.perf_counter()
        try:
            setup = self._setup
            ahead = self._built_ahead(request)
            if ahead is None:
                schedules = [[self._motion(ref) for ref in request.schedules[name]]
                             for name in setup.joint_names]
                points = controller_points(schedules, request.start)
                data, relative_error = _encoded(request.stamp_ns, setup.joint_names, points)
            else:
                points, encoded, relative_error = ahead
                stamp_into(encoded, request.stamp_ns)
                data = bytes(encoded)
            self._served = {name: tuple(request.schedules[name]) for name in setup.joint_names}
        except Exception:
            return BuildReply(request.serial, error=traceback.format_exc(),
                              seconds=time.perf_counter() - began)
        self._built = request.serial, points
        return BuildReply(request.serial, data, seconds=time.perf_counter() - began,
                          points=len(points.offsets_ns), degree=points.degree,
                          relative_error=relative_error, ahead=ahead is not None)

    @property
    def ahead_due(self) -> bool:
        """Whether the last plan's trajectory may be built ahead (build_ahead)."""
        return self._candidate is not None

    def build_ahead(self) -> None:
        """
        Build the points of the last plan before the stream asks for them, where that is exact.

        A plan from rest, after a quiet spell (AHEAD_QUIET_S): the stream starts its motions
        `delay` later (the plan's round trip) and asks for the points from that instant; every
        joint not in the plan rests by the plan's `now`, in the schedule it had in the last
        build. The points of the motions started `delay` later from `now + delay` are then
        those of the motions as planned from `now` (to rounding), whatever the delay. `build`
        uses them if its request is that (its schedules, one common delay).
        """
        candidate, self._candidate = self._candidate, None
        if candidate is None or self._setup is None:
            return
        now, refs = candidate
        schedules = {name: (ref,) for name, ref in refs.items()}
        for name in self._setup.joint_names:
            if name not in refs:
                served = self._served.get(name)
                if served is None or self._motion(served[-1]).end_time > now:
                    return
                schedules[name] = served
        try:
            points = controller_points([[self._motion(ref) for ref in schedules[name]]
                                        for name in self._setup.joint_names], now)
            data, relative_error = _encoded(0, self._setup.joint_names, points)
        except Exception:  # (the build asked for reports it)
            return
        self._ahead = now, frozenset(refs), schedules, (points, bytearray(data), relative_error)

    def _built_ahead(self, request: BuildRequest
                     ) -> Optional[Tuple[ControllerPoints, bytearray, Tuple[float, ...]]]:
        """Return what was built ahead (points, message, error) if `request` asks for it."""
        ahead, self._ahead = self._ahead, None
        if ahead is None:
            return None
        now, planned, schedules, (points, data, relative_error) = ahead
        delays = set()
        for name, schedule in request.schedules.items():
            if name in planned:  # the stream started it later: by how much
                if len(schedule) != 1 or schedule[0].payload != schedules[name][0].payload:
                    return None
                delays.add(schedule[0].delay)
            elif tuple(schedule) != schedules[name]:
                return None
        if len(delays) != 1:
            return None
        delay = delays.pop()
        if abs(request.start - (now + delay)) > AHEAD_TOLERANCE_S:
            return None
        return replace(points, times=points.times + delay), data, relative_error

    @property
    def deviation_due(self) -> bool:
        """Whether the path deviation of the last trajectory built is still to be sent."""
        return self._built is not None

    def path_deviation(self) -> Optional[PathDeviation]:
        """Return the path deviation of the last trajectory built, once (None: none new)."""
        if self._built is None:
            return None
        (serial, points), self._built = self._built, None
        return PathDeviation(serial, points_path_deviation(points, PATH_SAMPLES))


def _encoded(stamp_ns: int, joint_names: Sequence[str], points: ControllerPoints
             ) -> Tuple[bytes, Tuple[float, ...]]:
    """Return the message of `points` stamped `stamp_ns`, and their relative error bound."""
    return (encode_joint_trajectory(stamp_ns, joint_names, points.offsets_ns, points.positions,
                                    points.velocities, points.accelerations),
            tuple(points.relative_error_bound().tolist()))


def _scheduling_first(items: Sequence[WorkItem], planners: Mapping[str, object]
                      ) -> List[WorkItem]:
    """Return `items` with the joints that schedule another's modes first (stable)."""
    scheduling = {getattr(planner, 'scheduling_joint', None) for planner in planners.values()}
    return sorted(items, key=lambda item: item.joint not in scheduling)


def serve(connection: Connection, service: Optional[PlanningService] = None) -> None:
    """
    Answer the messages of `connection` until it closes.

    Plans come first: a BuildRequest waits while another message is waiting (the latest
    BuildRequest replaces an older one that has not started). Idle, the planner builds the
    trajectory of a plan ahead, while the reply travels and the stream commits it
    (PlanningService.build_ahead), and sends the path deviation of the last trajectory built
    once nothing has come for FOLLOW_UP_IDLE_S. Python's garbage collector runs then too,
    never during a request (IdleCollector).
    """
    service = service or PlanningService()
    build: Optional[BuildRequest] = None
    with IdleCollector() as collector:
        while True:
            if build is not None and not connection.poll(0.0):
                request, build = build, None
                connection.send(service.handle(request))
                continue
            if build is None and service.ahead_due and not connection.poll(0.0):
                service.build_ahead()
                continue
            quiet = build is None and (service.deviation_due or collector.due)
            if quiet and not connection.poll(FOLLOW_UP_IDLE_S):
                if service.deviation_due:
                    connection.send(service.path_deviation())
                collector.collect()
                continue
            if collector.overdue:  # (never quiet for long: collect anyway)
                collector.collect()
            try:
                message = connection.recv()
            except EOFError:
                return
            if isinstance(message, BuildRequest):
                build = message
                continue
            connection.send(service.handle(message))
            if isinstance(message, Setup):  # (the Setup's objects live until the next one)
                collector.settle()


class IdleCollector:
    """
    Keep Python's garbage collector out of requests, for the time of a `with` block.

    A collection of every generation costs ~10 ms in the planner (the imports' objects), one
    of the youngest ~0.1 ms, and the automatic collector starts one whenever allocations pass
    its thresholds: in the middle of a plan. So it is off: the objects alive at the start
    (and after each Setup, see serve) are frozen (gc.freeze: never scanned again), and serve
    calls `collect` once the channel is quiet and `due` says the allocations since the last
    collection reached the collector's own first threshold: the young generations (~20 us),
    every GC_FULL_EVERY-th time all of them (~0.3-2 ms), as the automatic collector's ratio
    is. Plans make no reference cycles (their garbage goes by reference counting); the
    collection is for what does. The collector's state is restored at the end of the block.
    """

    def __init__(self) -> None:
        self._enabled = gc.isenabled()
        self._young = 0  # young collections since the last full one

    def __enter__(self) -> 'IdleCollector':
        gc.disable()
        self.settle()
        return self

    def __exit__(self, *exception: object) -> None:
        gc.unfreeze()
        if self._enabled:
            gc.enable()

    @property
    def due(self) -> bool:
        """Whether the allocations since the last collection call for one."""
        return gc.get_count()[0] >= gc.get_threshold()[0]

    @property
    def overdue(self) -> bool:
        """Whether the allocations since the last collection passed GC_BACKLOG."""
        return gc.get_count()[0] > GC_BACKLOG

    def settle(self) -> None:
        """Collect every generation, then freeze what lives (never scanned again)."""
        gc.collect()
        gc.freeze()

    def collect(self) -> None:
        """Collect the young generations, or every generation each GC_FULL_EVERY-th time."""
        self._young += 1
        if self._young >= GC_FULL_EVERY:
            self._young = 0
            gc.collect()
        else:
            gc.collect(1)


def _watch_parent(parent: int) -> None:
    """End this process once its parent is gone (a busy planner misses the socket's EOF)."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(0)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the planner process: ``FD PARENT_PID``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    descriptor, parent = int(argv[0]), int(argv[1])
    try:
        os.nice(PLANNER_NICE)
    except OSError:  # (not allowed here: plan at the node's priority)
        pass
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name='parent_watch').start()
    connection = Connection(descriptor)
    try:
        serve(connection)
    except (BrokenPipeError, ConnectionResetError):  # the node went away mid-reply
        pass
    finally:
        connection.close()
    return 0


# ---------------------------------------------------------------------------------------------
# the node's side


def _reply_key(message: object) -> Tuple[str, int]:
    """Return the key a request and its reply share: (kind, serial or generation)."""
    if isinstance(message, (Setup, Ready)):
        return 'setup', message.generation
    if isinstance(message, (PlanRequest, PlanReply)):
        return 'plan', message.serial
    if isinstance(message, PathDeviation):  # (owed by no request)
        return 'deviation', message.serial
    return 'build', message.serial


def planner_command() -> List[str]:
    """Return the command line of the planner process (its socket's fd and our pid follow)."""
    return [sys.executable, '-m', 'vibration_shaping_ros.nodes.planner_process']


class PlannerProcess:
    """
    The planner child process, seen from the node: start, send, receive, supervise, restart.

    Replies go to `on_message(message)`, called on this object's reader thread. A child that
    exits, or answers nothing for longer than the allowance of a message it owes a reply
    (`timeout` s unless `send` says otherwise; START_TIMEOUT_S for a Setup: imports after a
    start, the designs of profile auto), is a fault: `on_fault(reason)` is
    called (the child is killed if need be), and the child restarted with the latest Setup,
    after RESTART_PAUSE_S (doubling up to RESTART_PAUSE_MAX_S while faults follow each other
    without a Ready in between). `state` is 'starting' until the first Ready, 'ready' while
    the child answers, 'restarting' from a fault to the next Ready.
    """

    def __init__(self, setup: Setup, on_message: Callable[[object], None],
                 on_fault: Callable[[str], None], timeout: float,
                 command: Optional[Sequence[str]] = None) -> None:
        self._setup = setup
        self._on_message = on_message
        self._on_fault = on_fault
        self._timeout = timeout
        self._command = list(command) if command is not None else planner_command()
        self._lock = threading.Lock()  # guards the fields below and serialises the sends
        self._process: Optional[subprocess.Popen] = None
        self._connection: Optional[Connection] = None
        self._owed: Dict[Tuple[str, int], float] = {}  # replies owed -> their allowance (s)
        self._progress = 0.0  # monotonic instant of the last reply (or first wait)
        self._closing = False
        self.state = 'starting'
        self.restarts = 0
        self.last_fault: Optional[str] = None
        self._pause = RESTART_PAUSE_S
        self._thread = threading.Thread(target=self._run, daemon=True, name='planner_reader')
        self._spawn()  # OSError: no planner, no node
        self._thread.start()

    @property
    def pid(self) -> Optional[int]:
        """Process id of the current child, None between a fault and its restart."""
        process = self._process
        return process.pid if process is not None else None

    @property
    def ready(self) -> bool:
        """Whether the child answers requests (state 'ready')."""
        return self.state == 'ready'

    def _spawn(self) -> None:
        """Start a child and send it the current Setup (lock held or not yet shared)."""
        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        # the same package as ours, wherever it was imported from
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [root, env.get('PYTHONPATH')]))
        try:
            self._process = subprocess.Popen(
                self._command + [str(theirs.fileno()), str(os.getpid())],
                pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL,
                start_new_session=True)
        except OSError:
            ours.close()
            raise
        finally:
            theirs.close()
        if self._setup.cpus:  # (at once, off the stream's CPUs while it starts up; it pins
            try:              # every thread of its own on configure)
                os.sched_setaffinity(self._process.pid, self._setup.cpus)
            except OSError:  # (it has already exited: the reader thread reports it)
                pass
        self._connection = Connection(ours.detach())
        self._owed = {}
        self._send(self._setup, max(self._timeout, START_TIMEOUT_S))

    def _send(self, message: object, allowance: float) -> bool:
        """Send `message` (lock held); False if the child cannot take it now."""
        connection = self._connection
        if connection is None:
            return False
        try:
            connection.send(message)
        except (OSError, ValueError):  # closed or broken: the reader reports the fault
            return False
        if not self._owed:
            self._progress = time.monotonic()
        self._owed[_reply_key(message)] = allowance
        return True

    def configure(self, setup: Setup) -> None:
        """Plan with `setup` from now on (kept for restarts)."""
        with self._lock:
            self._setup = setup
            self._send(setup, max(self._timeout, START_TIMEOUT_S))

    def send(self, message: object, allowance: Optional[float] = None) -> bool:
        """
        Send a request; False if the child is not ready (nothing sent).

        `allowance` (s, default `timeout`): how long the child may take to answer it.
        """
        with self._lock:
            return self.state == 'ready' and self._send(
                message, self._timeout if allowance is None else allowance)

    def close(self) -> None:
        """Close the socket (the child exits), wait for it (kill it if it lingers)."""
        with self._lock:
            self._closing = True
            connection, self._connection = self._connection, None
        if connection is not None:
            connection.close()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=STOP_TIMEOUT_S + 1.0)
        self._reap(STOP_TIMEOUT_S)

    def _reap(self, timeout: float) -> Optional[int]:
        """Wait for the child (kill it after `timeout` s); return its exit status."""
        process = self._process
        if process is None:
            return None
        try:
            return process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            return process.wait()

    def _run(self) -> None:
        """Reader thread: replies to on_message, faults to on_fault, restarts."""
        while True:
            with self._lock:
                if self._closing:
                    return
                connection, process = self._connection, self._process
                limit = max(self._owed.values(), default=None)
                progress = self._progress
            reason = None
            try:
                if connection.poll(0.1):
                    message = connection.recv()
                    with self._lock:
                        self._owed.pop(_reply_key(message), None)
                        self._progress = time.monotonic()
                        if isinstance(message, Ready) and message.generation == \
                                self._setup.generation:
                            self.state = 'ready'
                            self._pause = RESTART_PAUSE_S
                    self._on_message(message)
                    continue
                if limit is not None and time.monotonic() - progress > limit:
                    reason = (f'planner process {process.pid} hung (no reply for '
                              f'{limit:g} s); killed')
                    process.kill()
                elif process.poll() is not None:
                    reason = f'planner process {process.pid} exited (status {process.returncode})'
            except (EOFError, OSError, ValueError):
                with self._lock:
                    if self._closing:
                        return
                status = self._reap(1.0)
                reason = f'planner process {process.pid} exited (status {status})'
            if reason is not None:
                self._fault(reason)

    def _fault(self, reason: str) -> None:
        """Record the fault, tell the node, restart the child (after a pause) until it runs."""
        while True:
            with self._lock:
                connection, self._connection = self._connection, None
                self.state = 'restarting'
                self.last_fault = reason
                pause = self._pause
                self._pause = min(RESTART_PAUSE_MAX_S, 2.0 * pause)
            if connection is not None:
                connection.close()
            self._reap(1.0)
            self._on_fault(reason)
            deadline = time.monotonic() + pause
            while time.monotonic() < deadline:
                with self._lock:
                    if self._closing:
                        return
                time.sleep(0.05)
            with self._lock:
                if self._closing:
                    return
                self.restarts += 1
                try:
                    self._spawn()
                    return
                except OSError as error:
                    reason = f'cannot start the planner process: {error}'


if __name__ == '__main__':
    from vibration_shaping_ros.nodes import planner_process

    sys.exit(planner_process.main())
