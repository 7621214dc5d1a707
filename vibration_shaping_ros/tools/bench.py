"""
Benchmarks of the core and of the trajectory_generator node (`vibration-shaping bench`).

Core (in this process, no ROS):
- planning one goal for 6 joints with 2 modes each (MotionPlanner.plan: reference, smoothing
  filter and shaper, and its MotionSampler's layout), for damped_jerk+zv and ruckig+zvd; and
  the same with every interval's Taylor data (MotionSampler.table: what the node's planner
  process sends with each motion);
- sampling one setpoint for the 6 joints (ShapedMotion.state_at at one time per joint, as the
  node's timer does), all joints moving;
- replanning one moving joint (ShapedMotion.replanned);
- building ~/planned_trajectory in the node's planner process after a plan from rest
  (PlanningService.build: the controller points of the 6 joints, their message, error bound
  and path deviation), for damped_jerk+zv;
- the real-time factor of StreamingSimulator for 6 joints x 3 modes fed at 1 kHz.

ROS (`--ros`, separate processes and real DDS): the INSTALLED trajectory_generator (found as
`ros2 run` finds it) is started with a generated parameter file (6 joints, rate_hz 1000); this
process publishes goals and listens to the stream. Figures: goal-to-first-new-setpoint latency
from rest, the stream's rate, periods (receive times and header stamps), late share, stamp
drift against the ideal timer grid and against the published plan, and the CPU share of the
generator's stream process and of its planner process (/proc/<pid>/stat). Five phases: "hold"
(no goals), "latency" (small goals from rest, each sent once the previous one is reached),
"moving" (full back-and-forth moves for --seconds, each goal sent as soon as the previous one
is reached), "storm" (STORM_RATE_HZ valid goals per second, random joints and positions) and
"auto" (the node switched to profile auto, whose plans take tens of ms to seconds: moves from
rest, each goal sent once the previous one is reached). Build and source the workspace first
(scripts/setup_env.sh, then .ws/install/local_setup.bash); the venv is added to the generator's
AMENT_PREFIX_PATH. Set VSR_BENCH_DOMAIN_ID to choose the ROS domain (default: a random one in
1..101, discovery limited to this machine).

These are benchmarks, not tests: they print figures and say which targets were met. Start them
with OPENBLAS_NUM_THREADS=1 (BLAS threads make small matrix products far slower on a few
cores); the generator process is always started with it.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import importlib.metadata
import json
import math
import os
import platform
import random
import signal
import struct
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, TextIO, Tuple

import numpy as np

from . import executables
from .arguments import UsageError
from .executables import PACKAGE
from ..core.flexible_axis import FlexibleAxis
from ..core.hermite import interpolate
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.shaped_motion import sample_tables

EXECUTABLE = 'trajectory_generator'
NODE_NAME = 'trajectory_generator'

PLAN_METHODS = ('damped_jerk+zv', 'ruckig+zvd')
"""Methods of the core benchmarks: the node's usual profile and the time-optimal one."""

DEFAULT_ROS_METHOD = 'damped_jerk+zv'
RATE_HZ = 1000.0
LATE_MARGIN = 0.5e-3  # s: a period longer than 1/rate + this is late
Pinning = Tuple[Tuple[int, ...], Tuple[int, ...]]  # (stream CPUs, planner CPUs); empty: any

TARGETS = {
    'plan_median_s': 1e-3,
    'plan_p99_s': 3e-3,  # damped_jerk+zv
    'sample_median_s': 20e-6,
    'build_median_s': 2e-3,  # ~/planned_trajectory in the planner process
    'simulator_rtf': 20.0,
    'latency_p99_s': 5e-3,
    'late_share': 0.01,  # received
    'late_share_stamp': 0.005,
    'cpu_share': 0.25,  # the stream process
    'rate_share': 0.98,  # of rate_hz, stamped, during the goal storm and with profile auto
}
STORM_RATE_HZ = 1000.0
STORM_SECONDS = 10.0  # (at most; a third of --seconds)
AUTO_SECONDS = 30.0  # (at most; --seconds)


@dataclass(frozen=True)
class BenchJoint:
    """One benchmark joint: limits, the 2 planning modes and the simulator's 3 modes."""

    name: str
    limits: JointLimits
    modes: Tuple[Mode, ...]
    plant_modes: Tuple[Mode, ...]
    home: float


def _joint(name, vmax, amax, jmax, modes, extra, home):
    return BenchJoint(name, JointLimits(vmax, amax, jmax, -3.0, 3.0),
                      tuple(Mode(f, z) for f, z in modes),
                      tuple(Mode(f, z) for f, z in modes + [extra]), home)


JOINTS = (
    _joint('joint1', 1.5, 4.0, 40.0, [(2.5, 0.02), (9.8, 0.06)], (23.0, 0.05), 0.0),
    _joint('joint2', 1.2, 3.0, 30.0, [(3.2, 0.04), (11.0, 0.05)], (27.0, 0.06), -0.2),
    _joint('joint3', 2.0, 6.0, 80.0, [(6.5, 0.05), (17.5, 0.08)], (41.0, 0.05), 0.3),
    _joint('joint4', 2.0, 6.0, 80.0, [(5.0, 0.03), (14.0, 0.06)], (33.0, 0.04), 0.0),
    _joint('joint5', 3.0, 12.0, 200.0, [(12.0, 0.05), (31.0, 0.08)], (60.0, 0.05), 0.5),
    _joint('joint6', 3.0, 12.0, 200.0, [(17.0, 0.08), (45.0, 0.10)], (80.0, 0.05), -0.5),
)
"""Six joints, 2 modes each (3 for the simulated plant), between -3 and 3 rad."""

_POSITIONS = (0.0, 0.8, -0.4, 1.5, 0.1, -1.2)
"""Goals of the planning benchmark cycle through these (moves of 0.8 to 1.9 rad)."""


@dataclass(frozen=True)
class Budget:
    """How long each core benchmark runs: at least `min_reps`, then until `seconds`."""

    min_reps: int
    max_reps: int
    seconds: float


@dataclass(frozen=True)
class Settings:
    """Repetition budgets of one run (full or --quick)."""

    plan: Budget
    sample: Budget
    replan: Budget
    build: Budget
    simulated_seconds: float


FULL = Settings(plan=Budget(20, 2000, 8.0), sample=Budget(300, 100000, 3.0),
                replan=Budget(20, 2000, 5.0), build=Budget(20, 1000, 5.0),
                simulated_seconds=20.0)
QUICK = Settings(plan=Budget(3, 200, 0.3), sample=Budget(50, 5000, 0.2),
                 replan=Budget(3, 200, 0.3), build=Budget(3, 200, 0.3), simulated_seconds=2.0)
BUILD_METHOD = 'damped_jerk+zv'
"""Method of the ~/planned_trajectory build benchmark (the node's usual profile)."""
BUILD_DELAY = 2e-3
"""s: how much later than planned the stream starts a plan from rest (when it is ready)."""


# ---------------------------------------------------------------------------------------------
# statistics and machine


def stats(samples: Sequence[float], unit: str = '_s') -> Dict[str, float]:
    """Return n, median, p99, mean, min and max of `samples` (keys end in `unit`)."""
    values = np.asarray(samples, dtype=float)
    if values.size == 0:
        return {'n': 0}
    return {'n': int(values.size), f'median{unit}': float(np.median(values)),
            f'p99{unit}': float(np.percentile(values, 99)), f'mean{unit}': float(np.mean(values)),
            f'min{unit}': float(np.min(values)), f'max{unit}': float(np.max(values))}


def _version(*distributions: str) -> Optional[str]:
    for name in distributions:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def machine_info() -> Dict[str, Any]:
    """Describe the machine: CPU model, cores, load, Python and library versions."""
    model = None
    try:
        with open('/proc/cpuinfo') as stream:
            for line in stream:
                if line.lower().startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        'cpu_model': model or platform.processor() or 'unknown',
        'cores': os.cpu_count(),
        'usable_cores': usable,
        'load_average': load,
        'system': f'{platform.system()} {platform.machine()}',
        'python': f'{platform.python_implementation()} {platform.python_version()}',
        'numpy': np.__version__,
        'scipy': _version('scipy'),
        'ruckig': _version('ruckig'),
        'openblas_num_threads': os.environ.get('OPENBLAS_NUM_THREADS'),
    }


def _repeat(function: Callable[[int], Any], budget: Budget) -> List[float]:
    """Time `function(rep)` (s) for the budget's repetitions."""
    durations: List[float] = []
    deadline = time.perf_counter() + budget.seconds
    clock = time.perf_counter_ns
    while len(durations) < budget.max_reps and (len(durations) < budget.min_reps
                                                or time.perf_counter() < deadline):
        start = clock()
        function(len(durations))
        durations.append((clock() - start) * 1e-9)
    return durations


# ---------------------------------------------------------------------------------------------
# core benchmarks


def planners(method: str, joints: Sequence[BenchJoint] = JOINTS) -> List[MotionPlanner]:
    """Return one MotionPlanner per joint for `method` ('profile+shaper')."""
    return [MotionPlanner.from_method(method, joint.limits, joint.modes) for joint in joints]


def _move(rep: int, index: int) -> Tuple[float, float]:
    """Start and goal of joint `index` in repetition `rep`."""
    count = len(_POSITIONS)
    return _POSITIONS[(rep + index) % count], _POSITIONS[(rep + index + 1) % count]


def sample_setpoint(motions: Sequence[Any], time_s: float) -> np.ndarray:
    """Sample every joint at `time_s` as the node's tick does: shape (4, joints)."""
    return np.array([motion.state_at(time_s) for motion in motions]).T


def bench_plan(method: str, budget: Budget) -> Dict[str, Any]:
    """
    Time planning one goal for all 6 joints: plan and sampler layout, then the tables.

    The figures are for the plan and layout; `with_table` adds every interval's Taylor data
    of the 6 motions, computed together (shaped_motion.sample_tables) as the node's planner
    process does.
    """
    chain = planners(method)
    per_joint: List[float] = []
    goals: List[Tuple[float, float]] = []  # (plan and layout, with the tables), per goal
    clock = time.perf_counter_ns

    def goal(rep: int) -> None:
        planned = 0
        motions = []
        for index, planner in enumerate(chain):
            start, target = _move(rep, index)
            begin = clock()
            motion = planner.plan(start, target, 10.0 * rep)
            motion.sampler  # its layout
            laid = clock()
            per_joint.append((laid - begin) * 1e-9)
            planned += laid - begin
            motions.append(motion)
        begin = clock()
        sample_tables(motions)
        goals.append((planned * 1e-9, (planned + clock() - begin) * 1e-9))

    goal(0)  # warm-up (imports, caches)
    per_joint.clear()
    goals.clear()
    _repeat(goal, budget)
    result = stats([planned for planned, _ in goals])
    result['per_joint'] = stats(per_joint)
    result['with_table'] = stats([tabled for _, tabled in goals])
    return result


def _motions(method: str) -> List[Any]:
    return [planner.plan(*_move(0, index), 0.0)
            for index, planner in enumerate(planners(method))]


def bench_sample(method: str, budget: Budget, motions: Optional[Sequence[Any]] = None
                 ) -> Dict[str, Any]:
    """Time sampling one setpoint of the 6 joints, all moving, at random instants."""
    motions = list(motions if motions is not None else _motions(method))
    last = min(motion.end_time for motion in motions)
    rng = np.random.default_rng(1)
    times = rng.uniform(0.02 * last, 0.98 * last, size=budget.max_reps).tolist()
    sample_setpoint(motions, times[0])
    result = stats(_repeat(lambda rep: sample_setpoint(motions, times[rep]), budget))
    rest = max(motion.end_time for motion in motions) + 1.0
    result['at_rest'] = stats(_repeat(lambda rep: sample_setpoint(motions, rest),
                                      Budget(budget.min_reps, budget.min_reps, 0.0)))
    return result


def bench_replan(method: str, budget: Budget, motions: Optional[Sequence[Any]] = None
                 ) -> Dict[str, Any]:
    """Time replanning one moving joint: new goals (reversals and extensions) mid-motion."""
    motions = list(motions if motions is not None else _motions(method))
    fractions = (0.2, 0.35, 0.5, 0.65, 0.8)

    def replan(rep: int) -> None:
        index = rep % len(motions)
        motion = motions[index]
        fraction = fractions[(rep // len(motions)) % len(fractions)]
        instant = motion.start_time + fraction * motion.duration
        if rep % 2:
            goal = motion.start_position  # reversal
        else:
            goal = float(np.clip(motion.goal + 0.3 * np.sign(motion.goal - motion.start_position),
                                 -2.9, 2.9))
        motion.replanned(instant, goal)

    return stats(_repeat(replan, budget))


def bench_build(method: str, budget: Budget) -> Dict[str, Any]:
    """
    Time building ~/planned_trajectory after a plan from rest: PlanningService.build.

    Each repetition plans a goal for every joint from rest (PlanningService.plan, not timed;
    synchronization none), then times the build the stream asks for: every joint's schedule
    the motion just planned, started BUILD_DELAY later (a delayed MotionRef, as the stream
    starts a plan from rest), from its start on. `points`: the messages' number of points.
    """
    from ..nodes.planner_process import (BuildRequest, PlannedMotion, PlanningService,
                                         PlanRequest, Setup, WorkItem)
    names = tuple(joint.name for joint in JOINTS)
    chain = dict(zip(names, planners(method)))
    service = PlanningService()
    service.handle(Setup(1, names, chain))
    durations: List[float] = []
    points: List[int] = []
    clock = time.perf_counter_ns

    def build(rep: int) -> None:
        now = 10.0 * rep
        moves = [_move(rep, index) for index in range(len(names))]
        items = tuple(WorkItem(name, PlannedMotion.of(chain[name].hold(start, now - 1.0),
                                                      True).ref, goal)
                      for name, (start, goal) in zip(names, moves))
        planned = service.plan(PlanRequest(rep, 1, now, now, items))
        if planned.rejected or planned.error:
            raise RuntimeError(f'bench plan failed: {planned.rejected or planned.error}')
        request = BuildRequest(rep, 0, now + BUILD_DELAY,
                               {name: (planned.motions[name].delayed(BUILD_DELAY).ref,)
                                for name in names})
        begin = clock()
        reply = service.build(request)
        durations.append((clock() - begin) * 1e-9)
        if reply.error:
            raise RuntimeError(f'bench build failed: {reply.error}')
        points.append(reply.points)

    build(0)  # warm-up (imports, caches)
    durations.clear()
    points.clear()
    _repeat(build, budget)
    result = stats(durations)
    result['points'] = float(np.median(points))
    return result


def bench_simulator(simulated_seconds: float, rate_hz: float = RATE_HZ) -> Dict[str, Any]:
    """Real-time factor of 6 StreamingSimulators (3 modes each) fed one sample per joint."""
    count = max(2, int(round(simulated_seconds * rate_hz)) + 1)
    times = np.arange(count) / rate_hz
    feeds = []
    for index, joint in enumerate(JOINTS):
        planner = MotionPlanner.from_method('ruckig+zvd', joint.limits, joint.modes)
        # Back-and-forth moves filling the simulated time.
        motion = planner.plan(*_move(0, index), 0.0)
        period = motion.end_time + 0.2
        local = np.mod(times, 2.0 * period)
        forward = motion.evaluate(np.minimum(local, period))
        backward = planner.plan(motion.goal, motion.start_position, period).evaluate(
            np.maximum(local, period))
        states = np.where(local < period, forward, backward)
        feeds.append(list(zip(states[0].tolist(), states[1].tolist(), states[2].tolist())))
    simulators = [FlexibleAxis.from_modes(joint.plant_modes).streaming() for joint in JOINTS]
    stamps = times.tolist()
    steps: List[float] = []
    clock = time.perf_counter_ns
    begin = clock()
    for k, stamp in enumerate(stamps):
        start = clock()
        for simulator, feed in zip(simulators, feeds):
            p, v, a = feed[k]
            simulator.push(stamp, p, v, a)
        steps.append((clock() - start) * 1e-9)
    wall = (clock() - begin) * 1e-9
    result = stats(steps[1:])
    result.update({'simulated_s': stamps[-1], 'wall_s': wall,
                   'real_time_factor': stamps[-1] / wall, 'rate_hz': rate_hz,
                   'joints': len(JOINTS), 'modes_per_joint': len(JOINTS[0].plant_modes)})
    return result


def run_core(settings: Settings) -> Dict[str, Any]:
    """Run every core benchmark."""
    core: Dict[str, Any] = {'plan': {}, 'sample': {}, 'replan': {}}
    for method in PLAN_METHODS:
        core['plan'][method] = bench_plan(method, settings.plan)
        motions = _motions(method)
        core['sample'][method] = bench_sample(method, settings.sample, motions)
        core['replan'][method] = bench_replan(method, settings.replan, motions)
    core['build'] = {BUILD_METHOD: bench_build(BUILD_METHOD, settings.build)}
    core['simulator'] = bench_simulator(settings.simulated_seconds)
    return core


# ---------------------------------------------------------------------------------------------
# ROS benchmark


def params_yaml(method: str, rate_hz: float = RATE_HZ,
                joints: Sequence[BenchJoint] = JOINTS, cpus: Pinning = ((), ())) -> str:
    """Return the generator's parameter file (YAML) for the benchmark joints (`cpus`: pinning)."""
    profile, _, shaper = method.partition('+')
    lines = [f'{NODE_NAME}:', '  ros__parameters:',
             f'    joint_names: [{", ".join(joint.name for joint in joints)}]',
             '    joints:']
    for joint in joints:
        limits = joint.limits
        frequencies = ', '.join(repr(mode.frequency_hz) for mode in joint.modes)
        dampings = ', '.join(repr(mode.damping) for mode in joint.modes)
        lines += [f'      {joint.name}:',
                  f'        frequencies_hz: [{frequencies}]',
                  f'        damping_ratios: [{dampings}]',
                  f'        max_velocity: {limits.max_velocity!r}',
                  f'        max_acceleration: {limits.max_acceleration!r}',
                  f'        max_jerk: {limits.max_jerk!r}',
                  f'        min_position: {limits.min_position!r}',
                  f'        max_position: {limits.max_position!r}']
    lines += [f'    rate_hz: {float(rate_hz)!r}',
              f'    profile: {profile}',
              f'    shaper: {shaper or "none"}',
              f'    initial_positions: [{", ".join(repr(j.home) for j in joints)}]']
    lines += [f'    {name}: [{", ".join(str(cpu) for cpu in listed)}]'
              for name, listed in zip(('stream_cpus', 'planner_cpus'), cpus) if listed]
    return '\n'.join(lines) + '\n'


def default_pinning() -> Pinning:
    """Return (stream CPUs, planner CPUs): one usable CPU each where there are two or more."""
    usable = sorted(os.sched_getaffinity(0))
    return ((usable[0],), (usable[1],)) if len(usable) >= 2 else ((), ())


def find_executable(package: str = PACKAGE, name: str = EXECUTABLE) -> str:
    """Find an installed executable the way `ros2 run` does; raise RuntimeError otherwise."""
    try:
        return executables.find_executable(name, package)
    except LookupError as error:
        raise RuntimeError(str(error)) from None


def _process_tree(pid: int) -> List[int]:
    """Return `pid` and its descendants (Linux /proc)."""
    tree, queue = [], [pid]
    while queue:
        current = queue.pop()
        tree.append(current)
        try:
            for task in os.listdir(f'/proc/{current}/task'):
                with open(f'/proc/{current}/task/{task}/children') as stream:
                    queue += [int(child) for child in stream.read().split()]
        except OSError:
            continue
    return tree


def cpu_seconds_split(pid: int) -> Tuple[float, float]:
    """
    User + system CPU time (s) of a process and of its descendants, from /proc/<pid>/stat.

    Each process's stat is read once, so the two add up to the tree's time at one reading.
    """
    ticks = os.sysconf('SC_CLK_TCK')
    own = descendants = 0
    for member in _process_tree(pid):
        try:
            with open(f'/proc/{member}/stat') as stream:
                fields = stream.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        used = int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15)
        if member == pid:
            own += used
        else:
            descendants += used
    return own / ticks, descendants / ticks


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of a process and its descendants."""
    return sum(cpu_seconds_split(pid))


def _cdr_stamp_ns(data: bytes) -> int:
    """header.stamp (ns) of a serialized message that starts with a std_msgs/Header."""
    little = data[1] in (1, 3)
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def _positions(data: bytes) -> Tuple[float, ...]:
    """Positions of the first point of a serialized JointTrajectory."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    message = deserialize_message(data, JointTrajectory)
    return tuple(message.points[0].positions) if message.points else ()


class _Record:
    """
    Stream messages as received: receive times (monotonic, wall; ns) and the raw message.

    The probe keeps the serialized messages and decodes them after the run, so that its own
    load while listening stays small (deserializing in Python costs tens of microseconds).
    """

    __slots__ = ('mono', 'wall', 'raw', 'stamp', 'positions')

    def __init__(self) -> None:
        self.mono: List[int] = []
        self.wall: List[int] = []
        self.raw: List[bytes] = []
        self.stamp: List[int] = []
        self.positions: List[Tuple[float, ...]] = []

    def __len__(self) -> int:
        return len(self.mono)

    def decode(self) -> None:
        """Fill `stamp` (ns) and `positions` from the raw messages."""
        self.stamp = [_cdr_stamp_ns(data) for data in self.raw]
        self.positions = [_positions(data) for data in self.raw]


def _period_stats(mono_ns: np.ndarray, stamp_ns: np.ndarray, period: float) -> Dict[str, Any]:
    """Rate, periods and lateness of one window of the stream."""
    count = len(mono_ns)
    if count < 3:
        return {'messages': count}
    received = np.diff(mono_ns) * 1e-9
    stamped = np.diff(stamp_ns) * 1e-9
    span = (mono_ns[-1] - mono_ns[0]) * 1e-9
    stamp_span = (stamp_ns[-1] - stamp_ns[0]) * 1e-9
    return {
        'messages': count,
        'window_s': span,
        'achieved_rate_hz': (count - 1) / span,
        'stamped_rate_hz': (count - 1) / stamp_span,
        'receive_period': stats(received),
        'stamp_period': stats(stamped),
        'late_share_receive': float(np.mean(received > period + LATE_MARGIN)),
        'late_share_stamp': float(np.mean(stamped > period + LATE_MARGIN)),
        'missed_ticks': max(0, int(round(stamp_span / period)) + 1 - count),
        'longest_gap_s': float(np.max(stamped)),
        'grid': timer_grid(stamp_ns, period),
    }


_EARLY = 100e-6  # s: stamps this much before the grid still count as on time (not a period late)


def timer_grid(stamp_ns: np.ndarray, period: float, block_s: float = 1.0) -> Dict[str, float]:
    """
    Stamps against the timer's ideal grid: lateness and whether an offset accumulates.

    rcl timers run on an absolute grid (missed periods are skipped), so a stamp is a grid
    instant plus the callback's lateness. Per `block_s` of stamps the grid phase is the most
    frequent stamp phase (most ticks are nearly on time); its trend over the blocks is the
    drift, each stamp's distance after it the lateness (modulo one period).
    """
    t = (np.asarray(stamp_ns, dtype=np.int64) - stamp_ns[0]) * 1e-9
    phase = np.mod(t, period)
    bins = max(8, int(round(period / 20e-6)))
    blocks = np.floor(t / block_s).astype(np.int64)
    bounds = np.flatnonzero(np.diff(blocks)) + 1
    centres, grid = [], []
    for start, stop in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(t)]])):
        chunk = phase[start:stop]
        if len(chunk) < 8:
            continue
        histogram, edges = np.histogram(chunk, bins=bins, range=(0.0, period))
        best = int(np.argmax(histogram))
        # refine: circular mean of the stamps within one bin of the mode
        centre = 0.5 * (edges[best] + edges[best + 1])
        near = chunk[np.abs(np.mod(chunk - centre + period / 2, period) - period / 2)
                     <= 1.5 * period / bins]
        angle = np.angle(np.mean(np.exp(2j * np.pi * near / period)))
        centres.append(float(np.mean(t[start:stop])))
        grid.append(np.mod(angle * period / (2 * np.pi), period))
    grid = np.unwrap(np.array(grid), period=period)
    if len(grid) > 1:
        slope = float(np.polyfit(centres, grid, 1)[0])
    else:
        slope = 0.0
    reference = np.interp(t, centres, grid)
    lateness = np.mod(t - reference + _EARLY, period) - _EARLY
    return {
        'lateness_p50_s': float(np.percentile(lateness, 50)),
        'lateness_p99_s': float(np.percentile(lateness, 99)),
        'late_tick_share': float(np.mean(lateness > LATE_MARGIN)),
        'trend_s_per_s': slope,
        'accumulated_s': float(grid[-1] - grid[0]) if len(grid) else 0.0,
        'blocks': len(grid),
    }


class RosBench:
    """Drive the installed trajectory_generator from a probe node and record its stream."""

    def __init__(self, method: str, seconds: float, goals: int, hold_seconds: float,
                 log: Callable[[str], None], cpus: Pinning = ((), ())) -> None:
        self.method = method
        self.cpus = cpus
        self.seconds = seconds
        self.goals = goals
        self.hold_seconds = hold_seconds
        self.log = log
        self.period = 1.0 / RATE_HZ
        self.names = [joint.name for joint in JOINTS]
        self.records = _Record()
        self.planned: List[Tuple[int, int, bytes]] = []  # (mono, wall, raw message)
        self.goal_log: List[Dict[str, Any]] = []
        self.storm_goals = 0
        self.process: Optional[subprocess.Popen] = None

    # ---- process ----------------------------------------------------------------------------

    def _environment(self, domain: int) -> Dict[str, str]:
        env = dict(os.environ)
        env['OPENBLAS_NUM_THREADS'] = '1'
        env['ROS_DOMAIN_ID'] = str(domain)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_STATIC_PEERS', None)
        env.setdefault('PYTHONUNBUFFERED', '1')
        # The venv of this interpreter is an ament prefix too (rclpy, messages, middleware).
        prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
        marker = os.path.join(sys.prefix, 'share', 'ament_index')
        if os.path.isdir(marker) and sys.prefix not in prefixes:
            prefixes.append(sys.prefix)
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
        return env

    def _start(self, domain: int, workdir: str) -> None:
        executable = find_executable()
        params = os.path.join(workdir, 'bench_params.yaml')
        with open(params, 'w') as stream:
            stream.write(params_yaml(self.method, cpus=self.cpus))
        self.output = open(os.path.join(workdir, 'generator.log'), 'w+')
        self.process = subprocess.Popen(
            [executable, '--ros-args', '--params-file', params],
            env=self._environment(domain), stdout=self.output, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL)

    def _log_tail(self) -> str:
        self.output.flush()
        self.output.seek(0)
        lines = [line.strip() for line in self.output.read().splitlines() if line.strip()]
        return lines[-1] if lines else 'no output'

    def _check_alive(self) -> None:
        if self.process is not None and self.process.poll() is not None:
            raise RuntimeError(f'{EXECUTABLE} exited with status {self.process.returncode}: '
                               f'{self._log_tail()}')

    def _stop(self) -> None:
        process, self.process = self.process, None
        if process is None:
            return
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.terminate()
                try:
                    process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()

    # ---- ROS side ---------------------------------------------------------------------------

    def _on_setpoint(self, data: bytes) -> None:
        mono, wall = time.monotonic_ns(), time.time_ns()
        records = self.records
        records.mono.append(mono)
        records.wall.append(wall)
        records.raw.append(data)

    def _on_planned(self, data: bytes) -> None:
        self.planned.append((time.monotonic_ns(), time.time_ns(), bytes(data)))

    def _spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        checked = 0.0
        while not done():
            now = time.monotonic()
            if now > deadline:
                raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}: '
                                   f'{self._log_tail()}')
            if now - checked > 0.1:
                self._check_alive()
                checked = now
            self.executor.spin_once(timeout_sec=0.002)

    def _spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self._spin_until(lambda: time.monotonic() >= end, seconds + 5.0, 'time')

    def _at(self, target: Sequence[float]) -> bool:
        """Return True if the last three setpoints rest at `target`."""
        raw = self.records.raw
        # Bytes 4..12 hold header.stamp; the rest (names, positions, velocities ...) is equal
        # for equal setpoints.
        if len(raw) < 3 or not raw[-1][12:] == raw[-2][12:] == raw[-3][12:]:
            return False
        return all(abs(p - t) < 1e-9 for p, t in zip(_positions(raw[-1]), target))

    def _publish_goal(self, target: Sequence[float], kind: str) -> None:
        from sensor_msgs.msg import JointState

        message = JointState()
        message.name = list(self.names)
        message.position = [float(x) for x in target]
        hold = _positions(self.records.raw[-1]) if len(self.records) else ()
        entry = {'kind': kind, 'mark': len(self.records), 'hold': hold,
                 'target': tuple(float(x) for x in target)}
        entry['mono'] = time.monotonic_ns()
        entry['wall'] = time.time_ns()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(entry['wall'],
                                                                        1_000_000_000)
        self.goal_pub.publish(message)
        self.goal_log.append(entry)

    def run(self) -> Dict[str, Any]:
        """Start the generator, run the three phases, stop it; return the raw figures."""
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from ..nodes.runtime import make_executor

        # An own domain, on this machine only: the benchmark publishes goals.
        domain = int(os.environ.get('VSR_BENCH_DOMAIN_ID', 0)) or random.SystemRandom().randint(
            1, 101)
        self.domain = domain
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = None
        with tempfile.TemporaryDirectory(prefix='vsr_bench_') as workdir:
            try:
                node = rclpy.create_node('vibration_shaping_bench', context=context)
                self.goal_pub = node.create_publisher(JointState, f'/{NODE_NAME}/goal', 10)
                node.create_subscription(JointTrajectory, '/joint_trajectory',
                                         self._on_setpoint, 1000, raw=True)
                planned_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
                node.create_subscription(JointTrajectory, f'/{NODE_NAME}/planned_trajectory',
                                         self._on_planned, planned_qos, raw=True)
                from rclpy.parameter_client import AsyncParameterClient

                self.parameters = AsyncParameterClient(node, f'/{NODE_NAME}')
                self.executor = make_executor(context)
                self.executor.add_node(node)
                started = time.monotonic()
                self._start(domain, workdir)
                self._spin_until(lambda: len(self.records) > 10
                                 and self.goal_pub.get_subscription_count() > 0, 60.0,
                                 f'the first setpoints of {EXECUTABLE}')
                startup = time.monotonic() - started
                self._spin_for(0.5)
                result = self._phases()
                result.update({'executor': type(self.executor).__name__, 'startup_s': startup,
                               'domain_id': domain,
                               'method': self.method, 'rate_hz': RATE_HZ,
                               'cpus': [list(listed) for listed in self.cpus],
                               'joints': len(self.names),
                               'modes_per_joint': len(JOINTS[0].modes)})
                return result
            finally:
                try:
                    self._stop()
                finally:
                    if node is not None:
                        node.destroy_node()
                    rclpy.try_shutdown(context=context)
                    if getattr(self, 'output', None) is not None:
                        self.output.close()

    def _phases(self) -> Dict[str, Any]:
        pid = self.process.pid
        home = [joint.home for joint in JOINTS]
        windows: Dict[str, Dict[str, Any]] = {}

        # 1. Hold: every joint at rest, the node only streams.
        self.log(f'ros: hold stream, {self.hold_seconds:g} s')
        windows['hold'] = self._window(lambda: self._spin_for(self.hold_seconds), pid)

        # 2. Latency: small goals from rest, back and forth.
        self.log(f'ros: latency, {self.goals} goals from rest')
        delta = [0.05 if index % 2 == 0 else -0.05 for index in range(len(home))]
        rng = random.Random(7)

        def latency() -> None:
            for index in range(self.goals):
                target = [h + (d if index % 2 == 0 else 0.0) for h, d in zip(home, delta)]
                self._spin_for(rng.uniform(0.02, 0.04))  # random phase against the timer
                self._publish_goal(target, 'latency')
                self._spin_until(lambda: self._at(target), 60.0, f'goal {index} reached')
        windows['latency'] = self._window(latency, pid)

        # 3. Moving stream: full back-and-forth moves, a new goal as soon as one is reached.
        self.log(f'ros: moving stream, {self.seconds:g} s')
        far = [h + (0.9 if index % 2 == 0 else -0.9) for index, h in enumerate(home)]

        def moving() -> None:
            end = time.monotonic() + self.seconds
            count = 0
            while time.monotonic() < end:
                target = far if count % 2 == 0 else home
                self._publish_goal(target, 'moving')
                count += 1
                self._spin_until(lambda: self._at(target) or time.monotonic() >= end,
                                 self.seconds + 60.0, 'a moving goal reached')
        windows['moving'] = self._window(moving, pid)

        # 4. Goal storm: valid goals at STORM_RATE_HZ (random joints and positions).
        storm_seconds = max(1.0, min(STORM_SECONDS, self.seconds / 3.0))
        self.log(f'ros: goal storm, {STORM_RATE_HZ:g} goals/s for {storm_seconds:g} s')
        windows['storm'] = self._window(lambda: self._storm(storm_seconds), pid)
        self._publish_goal(home, 'storm_end')
        self._spin_until(lambda: self._at(home), 60.0, 'the goal after the storm reached')

        # 5. profile auto: plans of tens of ms to seconds in the planner process.
        auto_seconds = max(3.0, min(AUTO_SECONDS, self.seconds))
        self.log(f'ros: profile auto, {auto_seconds:g} s of moves from rest')
        near = [h + (0.3 if index % 2 == 0 else -0.3) for index, h in enumerate(home)]

        def auto() -> None:
            self._set_parameter('profile', 'auto')
            end = time.monotonic() + auto_seconds
            count = 0
            while time.monotonic() < end:
                target = near if count % 2 == 0 else home
                self._spin_for(0.05)  # from rest
                self._publish_goal(target, 'auto')
                count += 1
                self._spin_until(lambda: self._at(target), auto_seconds + 120.0,
                                 'an auto goal reached')
        windows['auto'] = self._window(auto, pid)
        return {'windows': windows, 'storm_goals': self.storm_goals}

    def _storm(self, seconds: float) -> None:
        """Publish valid goals at STORM_RATE_HZ for `seconds` (an absolute schedule)."""
        from sensor_msgs.msg import JointState

        rng = random.Random(11)
        # (a mark: the goal before it is compared with its plan up to here only)
        self.goal_log.append({'kind': 'storm', 'mark': len(self.records),
                              'mono': time.monotonic_ns(), 'wall': time.time_ns()})
        start = time.monotonic()
        while True:
            due = start + self.storm_goals / STORM_RATE_HZ
            now = time.monotonic()
            if due >= start + seconds:
                return
            if now < due:
                self.executor.spin_once(timeout_sec=due - now)
                continue
            joints = rng.sample(JOINTS, rng.randint(1, len(JOINTS)))
            self.goal_pub.publish(JointState(
                name=[joint.name for joint in joints],
                position=[joint.home + rng.uniform(-0.9, 0.9) for joint in joints]))
            self.storm_goals += 1

    def _set_parameter(self, name: str, value: Any) -> None:
        """Set one parameter of the generator (through its parameter service)."""
        from rclpy.parameter import Parameter

        future = self.parameters.set_parameters([Parameter(name, value=value)])
        self._spin_until(future.done, 30.0, f'the generator to set {name}')
        result = future.result().results[0]
        if not result.successful:
            raise RuntimeError(f'{EXECUTABLE} refused {name}={value!r}: {result.reason}')

    def _window(self, body: Callable[[], None], pid: int) -> Dict[str, Any]:
        """Run `body`; the records it spans and the CPU shares of the processes meanwhile."""
        first = len(self.records)
        (stream0, planner0), wall0 = cpu_seconds_split(pid), time.monotonic()
        own0 = time.process_time()
        body()
        (stream1, planner1), wall1 = cpu_seconds_split(pid), time.monotonic()
        own1 = time.process_time()
        wall = wall1 - wall0
        return {'first': first, 'last': len(self.records),
                'cpu_share': (stream1 - stream0) / wall,  # the stream process alone
                'planner_cpu_share': (planner1 - planner0) / wall,  # its descendants
                'bench_cpu_share': (own1 - own0) / wall,
                'wall_s': wall}


def _planned_messages(raw: Sequence[Tuple[int, int, bytes]]) -> List[Dict[str, Any]]:
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    plans = []
    for mono, wall, data in raw:
        message = deserialize_message(data, JointTrajectory)
        offsets = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                            for p in message.points])
        plans.append({'recv_mono': mono, 'recv_wall': wall,
                      'start_ns': _cdr_stamp_ns(data),
                      'offsets': offsets,
                      'positions': np.array([list(p.positions) for p in message.points]),
                      'velocities': np.array([list(p.velocities) for p in message.points]),
                      'accelerations': np.array([list(p.accelerations)
                                                 for p in message.points])})
    return plans


def analyse_ros(bench: RosBench, raw: Dict[str, Any]) -> Dict[str, Any]:
    """Turn the recorded stream, goals and plans into the reported figures."""
    records = bench.records
    records.decode()
    mono = np.array(records.mono, dtype=np.int64)
    wall = np.array(records.wall, dtype=np.int64)
    stamp = np.array(records.stamp, dtype=np.int64)
    positions = np.array(records.positions, dtype=float)
    period = bench.period
    result = {key: raw[key] for key in ('executor', 'startup_s', 'domain_id', 'method', 'rate_hz',
                                        'joints', 'modes_per_joint', 'cpus')}
    windows = {}
    for name, window in raw['windows'].items():
        span = slice(window['first'], window['last'])
        figures = _period_stats(mono[span], stamp[span], period)
        for key in ('cpu_share', 'planner_cpu_share', 'bench_cpu_share'):
            figures[key] = window[key]
        transport = (wall[span] - stamp[span]) * 1e-9
        figures['transport'] = stats(transport)
        if len(positions[span]) > 1:
            changing = np.any(positions[span][1:] != positions[span][:-1], axis=1)
            figures['moving_share'] = float(np.mean(changing))
        windows[name] = figures
    result['windows'] = windows
    result['goals_sent'] = sum(goal['kind'] != 'storm' for goal in bench.goal_log)
    result['storm_goals'] = raw['storm_goals']
    result['whole_run'] = timer_grid(stamp, period) if len(stamp) > 16 else {}

    plans = _planned_messages(bench.planned)
    result['plans_received'] = len(plans)
    # Match each goal with its plan: the first plan stamped (planned, at the generator) after
    # the goal was published; a plan built later for earlier motions (the generator defers
    # ~/planned_trajectory while goals wait) is stamped before. The stream up to the next goal
    # (or the storm) is compared with the last plan stamped before that: the one that holds
    # every motion of this goal (a plan deferred during a goal's planning may precede it).
    plan_starts = np.array([plan['start_ns'] for plan in plans], dtype=np.int64)
    latencies, to_ready, ready_to_stamp, setpoint_transport, first_steps = [], [], [], [], []
    auto_latencies = []
    plan_time, skipped = [], []
    offsets_by_goal: List[np.ndarray] = []
    errors: List[float] = []
    for number, goal in enumerate(bench.goal_log):
        if goal['kind'] == 'storm':
            continue
        after = bench.goal_log[number + 1] if number + 1 < len(bench.goal_log) else None
        following = after['mark'] if after is not None else len(records)
        choice = np.flatnonzero(plan_starts > goal['wall'])
        plan = plans[choice[0]] if choice.size else None
        if after is not None:
            choice = choice[plan_starts[choice] < after['wall']]
        final = plans[choice[-1]] if choice.size else None
        first = None
        if goal['kind'] in ('latency', 'auto'):  # from rest: the first setpoint that moves
            hold = goal['hold']
            first = next((k for k in range(goal['mark'], following)
                          if mono[k] > goal['mono'] and records.positions[k] != hold), None)
        if goal['kind'] == 'auto' and first is not None:
            auto_latencies.append((mono[first] - goal['mono']) * 1e-9)
        if goal['kind'] == 'latency':
            if first is not None:
                latencies.append((mono[first] - goal['mono']) * 1e-9)
                setpoint_transport.append((wall[first] - stamp[first]) * 1e-9)
                first_steps.append(float(np.max(np.abs(positions[first] - np.array(hold)))))
                if plan is not None:
                    # the plan's stamp is the instant the node put the new motion in place
                    to_ready.append((plan['start_ns'] - goal['wall']) * 1e-9)
                    ready_to_stamp.append((stamp[first] - plan['start_ns']) * 1e-9)
                    plan_time.append((plan['recv_wall'] - plan['start_ns']) * 1e-9)
                    # How far into its plan the stream is at its first new setpoint: the
                    # part of the motion before that was never streamed.
                    skipped.append(min(1.0, max(0.0, ((stamp[first] - plan['start_ns']) * 1e-9
                                                      - bench.period)
                                                / max(plan['offsets'][-1], bench.period))))
        if final is not None and len(final['offsets']):
            offsets, error = _against_plan(final, stamp[goal['mark']:following],
                                           positions[goal['mark']:following])
            if offsets.size:
                offsets_by_goal.append(offsets)
            if error is not None:
                errors.append(error)
    result['latency'] = stats(latencies)
    result['auto_latency'] = stats(auto_latencies)
    result['latency_breakdown'] = {
        'goal_to_plan_ready_s': stats(to_ready),
        'plan_ready_to_first_stamp_s': stats(ready_to_stamp),
        'plan_ready_to_plan_received_s': stats(plan_time),
        'skipped_share_of_motion': stats(skipped, unit=''),
        'setpoint_transport_s': stats(setpoint_transport),
        'first_step_max_rad': float(max(first_steps)) if first_steps else None,
    }
    if offsets_by_goal:
        everything = np.concatenate(offsets_by_goal)
        medians = np.array([np.median(o) for o in offsets_by_goal])
        result['against_plan'] = {
            'goals': len(offsets_by_goal),
            'time_offset_p50_s': float(np.median(np.abs(everything))),
            'time_offset_p99_s': float(np.percentile(np.abs(everything), 99)),
            'first_goal_median_s': float(medians[0]),
            'last_goal_median_s': float(medians[-1]),
            'trend_s_per_goal': float(np.polyfit(np.arange(len(medians)), medians, 1)[0])
            if len(medians) > 1 else 0.0,
            'max_position_error': float(max(errors)) if errors else None,
        }
    return result


def _against_plan(plan: Dict[str, Any], stamp: np.ndarray, positions: np.ndarray
                  ) -> Tuple[np.ndarray, Optional[float]]:
    """
    Return the stream's time offsets (s) against the published plan and its largest error.

    Over the samples stamped inside the plan: the plan is what a joint_trajectory_controller
    executes of it (core/hermite.interpolate), and an offset dt means the sample equals the
    plan dt after its stamp.
    """
    offsets = plan['offsets']
    relative = (stamp - plan['start_ns']) * 1e-9
    inside = (relative >= offsets[0]) & (relative <= offsets[-1])
    if not np.any(inside):
        return np.array([]), None
    relative, positions = relative[inside], positions[inside]
    accelerations = plan['accelerations'] if plan['accelerations'].size else None
    expected, velocity = interpolate(offsets, plan['positions'], plan['velocities'],
                                     accelerations, relative, orders=2)
    error = positions - expected
    speed = np.sum(velocity * velocity, axis=1)
    fast = speed > 0.04 * np.max(speed) if np.max(speed) > 0 else np.zeros(len(speed), bool)
    # A sample taken `offset` after its stamp: error = velocity * offset (least squares).
    offset = np.sum(error * velocity, axis=1)[fast] / speed[fast]
    return offset, float(np.max(np.abs(error)))


def run_ros(method: str, seconds: float, goals: int, hold_seconds: float,
            log: Callable[[str], None], cpus: Pinning = ((), ())) -> Dict[str, Any]:
    """Run the ROS benchmark and analyse it (the generator pinned to `cpus`)."""
    bench = RosBench(method, seconds, goals, hold_seconds, log, cpus)
    return analyse_ros(bench, bench.run())


# ---------------------------------------------------------------------------------------------
# targets and report


def targets(report: Dict[str, Any]) -> List[Dict[str, Any]]:
    """Return every target with its measured value and whether it was met."""
    rows = []

    def add(name: str, value: Optional[float], target: float, below: bool, unit: str) -> None:
        met = None if value is None else (value < target if below else value >= target)
        rows.append({'name': name, 'value': value, 'target': target,
                     'comparison': '<' if below else '>=', 'unit': unit, 'met': met})

    core = report['core']
    for method, figures in core['plan'].items():
        add(f'plan 6-joint goal {method} median', figures.get('median_s'),
            TARGETS['plan_median_s'], True, 's')
        if method == 'damped_jerk+zv':
            add(f'plan 6-joint goal {method} p99', figures.get('p99_s'),
                TARGETS['plan_p99_s'], True, 's')
    for method, figures in core['sample'].items():
        add(f'sample 6-joint setpoint {method} median', figures.get('median_s'),
            TARGETS['sample_median_s'], True, 's')
    for method, figures in core['build'].items():
        add(f'build ~/planned_trajectory {method} median', figures.get('median_s'),
            TARGETS['build_median_s'], True, 's')
    add('simulator real-time factor 6x3 modes at 1 kHz',
        core['simulator']['real_time_factor'], TARGETS['simulator_rtf'], False, 'x')
    ros = report.get('ros')
    if ros:
        add(f'ROS goal-to-first-setpoint latency p99 ({ros["method"]})',
            ros['latency'].get('p99_s'), TARGETS['latency_p99_s'], True, 's')
        windows = ros['windows']
        moving = windows.get('moving', {})
        for key, label, target in (('late_share_receive', 'received', 'late_share'),
                                   ('late_share_stamp', 'stamped', 'late_share_stamp')):
            add(f'ROS moving stream periods > 0.5 ms late ({label})', moving.get(key),
                TARGETS[target], True, 'share')
        add('ROS stream process CPU, moving stream', moving.get('cpu_share'),
            TARGETS['cpu_share'], True, 'share')
        hold = windows.get('hold', {})
        add('ROS hold stream periods > 0.5 ms late (received)', hold.get('late_share_receive'),
            TARGETS['late_share'], True, 'share')
        add('ROS stream process CPU, hold stream', hold.get('cpu_share'), TARGETS['cpu_share'],
            True, 'share')
        rate = ros['rate_hz']
        for name, label in (('storm', f'goal storm {STORM_RATE_HZ:g}/s'),
                            ('auto', 'profile auto')):
            window = windows.get(name, {})
            stamped = window.get('stamped_rate_hz')
            add(f'ROS {label}: stream rate / rate_hz (stamped)',
                None if stamped is None else stamped / rate, TARGETS['rate_share'], False,
                'share')
        auto = windows.get('auto', {})
        add('ROS profile auto: periods > 0.5 ms late (stamped)', auto.get('late_share_stamp'),
            TARGETS['late_share_stamp'], True, 'share')
        add('ROS profile auto: stream process CPU', auto.get('cpu_share'),
            TARGETS['cpu_share'], True, 'share')
    return rows


def _time(seconds: Optional[float]) -> str:
    if seconds is None or not math.isfinite(seconds):
        return '-'
    magnitude = abs(seconds)
    if magnitude >= 1.0:
        return f'{seconds:.3f} s'
    if magnitude >= 1e-3:
        return f'{seconds * 1e3:.3f} ms'
    return f'{seconds * 1e6:.1f} us'


def _value(value: Optional[float], unit: str) -> str:
    if value is None:
        return '-'
    if unit == 's':
        return _time(value)
    if unit == 'share':
        return f'{value * 100:.2f} %'
    return f'{value:.1f}{unit}'


def _stat_line(label: str, figures: Dict[str, Any]) -> str:
    if not figures.get('n'):
        return f'  {label:44s} no samples'
    return (f'  {label:44s} n={figures["n"]:<6d} median {_time(figures["median_s"]):>11s}  '
            f'p99 {_time(figures["p99_s"]):>11s}  max {_time(figures["max_s"]):>11s}')


def format_report(report: Dict[str, Any]) -> str:
    """Return the human-readable report."""
    machine = report['machine']
    out = [f'vibration-shaping bench ({report["mode"]})',
           f'machine: {machine["cpu_model"]}, {machine["cores"]} cores '
           f'({machine["usable_cores"]} usable), load average {machine["load_average"]} '
           f'at start, {machine.get("load_average_end")} at end',
           f'         {machine["system"]}; {machine["python"]}, numpy {machine["numpy"]}, '
           f'scipy {machine["scipy"]}, ruckig {machine["ruckig"]}; '
           f'OPENBLAS_NUM_THREADS={machine["openblas_num_threads"]}']
    if machine['openblas_num_threads'] != '1':
        out.append('warning: OPENBLAS_NUM_THREADS is not 1: small matrix products may be '
                   'much slower')
    core = report['core']
    out.append('')
    out.append('core (6 joints x 2 modes; times per 6-joint operation unless noted)')
    for method, figures in core['plan'].items():
        out.append(_stat_line(f'plan goal, {method}', figures))
        out.append(_stat_line(f'  per joint, {method}', figures['per_joint']))
        out.append(_stat_line('  with the sample tables (planner process)',
                              figures['with_table']))
    for method, figures in core['sample'].items():
        out.append(_stat_line(f'sample setpoint (moving), {method}', figures))
        out.append(_stat_line(f'  at rest, {method}', figures['at_rest']))
    for method, figures in core['replan'].items():
        out.append(_stat_line(f'replan one joint mid-motion, {method}', figures))
    for method, figures in core['build'].items():
        out.append(_stat_line(f'build ~/planned_trajectory (planner process), {method}',
                              figures))
        out.append(f'  {"  points per message (median)":44s} {figures["points"]:.0f}')
    sim = core['simulator']
    out.append(_stat_line(f'simulator step ({sim["joints"]} joints x {sim["modes_per_joint"]} '
                          'modes)', sim))
    out.append(f'  {"simulator real-time factor":44s} {sim["real_time_factor"]:.1f}x '
               f'({sim["simulated_s"]:.1f} s simulated at {sim["rate_hz"]:g} Hz in '
               f'{sim["wall_s"]:.3f} s)')
    ros = report.get('ros')
    if ros:
        out += _format_ros(ros)
    out.append('')
    out.append('targets')
    for row in report['targets']:
        verdict = {True: 'met', False: 'MISSED', None: 'n/a'}[row['met']]
        target = _value(row['target'], row['unit'])
        out.append(f'  {row["name"]:58s} {_value(row["value"], row["unit"]):>11s}  '
                   f'(target {row["comparison"]} {target})  {verdict}')
    return '\n'.join(out) + '\n'


def _pinning_text(cpus: Sequence[Sequence[int]]) -> str:
    """Return how the generator's processes were pinned, in words."""
    stream, planner = cpus
    if not stream and not planner:
        return 'not pinned'
    return (f'stream on CPU {", ".join(map(str, stream)) or "any"}, planner on CPU '
            f'{", ".join(map(str, planner)) or "any"}')


def _format_ros(ros: Dict[str, Any]) -> List[str]:
    out = ['', f'ROS (installed {EXECUTABLE}, {ros["joints"]} joints x '
               f'{ros["modes_per_joint"]} modes, {ros["method"]}, rate_hz {ros["rate_hz"]:g}; '
               f'{_pinning_text(ros["cpus"])}; '
               f'probe on {ros["executor"]}, domain {ros["domain_id"]}; '
               f'start-up {ros["startup_s"]:.2f} s; '
               f'{ros["goals_sent"]} goals and {ros["storm_goals"]} storm goals sent, '
               f'{ros["plans_received"]} plans received)']
    out.append(_stat_line('goal -> first new setpoint (from rest)', ros['latency']))
    out.append(_stat_line('  the same with profile auto', ros['auto_latency']))
    breakdown = ros['latency_breakdown']
    out.append(_stat_line('  goal publish -> plan in place',
                          breakdown['goal_to_plan_ready_s']))
    out.append(_stat_line('  plan in place -> first new stamp',
                          breakdown['plan_ready_to_first_stamp_s']))
    out.append(_stat_line('  plan in place -> planned_trajectory recv.',
                          breakdown['plan_ready_to_plan_received_s']))
    out.append(_stat_line('  setpoint stamp -> received', breakdown['setpoint_transport_s']))
    skipped = breakdown['skipped_share_of_motion']
    if skipped.get('n'):
        out.append(f'  {"share of the motion never streamed":44s} median '
                   f'{skipped["median"] * 100:.0f} %, max {skipped["max"] * 100:.0f} % '
                   '(the stream resumes that far into the plan)')
    if breakdown['first_step_max_rad'] is not None:
        out.append(f'  {"largest first step from the hold":44s} '
                   f'{breakdown["first_step_max_rad"]:.3g} rad')
    for name, figures in ros['windows'].items():
        if 'achieved_rate_hz' not in figures:
            out.append(f'  {name}: {figures.get("messages", 0)} messages only')
            continue
        moving = figures.get('moving_share')
        out.append(f'  stream "{name}": {figures["window_s"]:.1f} s, {figures["messages"]} '
                   f'messages, {figures["achieved_rate_hz"]:.1f} Hz received '
                   f'({figures["stamped_rate_hz"]:.1f} Hz stamped), moving '
                   f'{"-" if moving is None else f"{moving * 100:.0f} %"} of the ticks')
        out.append(_stat_line('    period from receive times', figures['receive_period']))
        out.append(_stat_line('    period from header stamps', figures['stamp_period']))
        grid = figures['grid']
        out.append(f'    {"late (> period + 0.5 ms)":42s} received '
                   f'{figures["late_share_receive"] * 100:.2f} %, stamped '
                   f'{figures["late_share_stamp"] * 100:.2f} %; missed ticks '
                   f'{figures["missed_ticks"]}; longest gap {_time(figures["longest_gap_s"])}')
        out.append(f'    {"stamps vs ideal timer grid":42s} lateness p50 '
                   f'{_time(grid["lateness_p50_s"])}, p99 {_time(grid["lateness_p99_s"])}, '
                   f'> 0.5 ms {grid["late_tick_share"] * 100:.2f} %; grid trend '
                   f'{grid["trend_s_per_s"] * 1e6:.3f} us/s '
                   f'(accumulated {_time(grid["accumulated_s"])})')
        out.append(_stat_line('    stamp -> received (transport)', figures['transport']))
        out.append(f'    {"CPU share, % of one core":42s} stream process '
                   f'{figures["cpu_share"] * 100:.1f} %, planner process '
                   f'{figures["planner_cpu_share"] * 100:.1f} % (probe: '
                   f'{figures["bench_cpu_share"] * 100:.1f} %)')
    whole = ros.get('whole_run')
    if whole:
        out.append(f'  {"whole run: stamps vs ideal timer grid":44s} trend '
                   f'{whole["trend_s_per_s"] * 1e6:.3f} us/s over {whole["blocks"]} s with '
                   f'setpoints, accumulated {_time(whole["accumulated_s"])}')
    plan = ros.get('against_plan')
    if plan:
        error = plan['max_position_error']
        out.append(f'  {"stream vs published plan at its stamps":44s} time offset p50 '
                   f'{_time(plan["time_offset_p50_s"])}, p99 {_time(plan["time_offset_p99_s"])}; '
                   f'first goal {_time(plan["first_goal_median_s"])}, last goal '
                   f'{_time(plan["last_goal_median_s"])} ({plan["goals"]} goals); max position '
                   f'error {"-" if error is None else f"{error:.2e}"}')
    return out


def run(quick: bool = False, ros: bool = False, seconds: Optional[float] = None,
        goals: Optional[int] = None, method: str = DEFAULT_ROS_METHOD,
        log: Callable[[str], None] = lambda text: None,
        cpus: Optional[Pinning] = None) -> Dict[str, Any]:
    """Run the benchmarks; return the report (JSON-ready). `cpus`: default_pinning()."""
    settings = QUICK if quick else FULL
    if ros:
        try:
            import rclpy  # noqa: F401
        except ImportError:
            raise RuntimeError('--ros needs rclpy (ROS 2 Jazzy)') from None
        find_executable()  # fail before the core benchmarks, not after
    report: Dict[str, Any] = {'mode': 'quick' if quick else 'full', 'machine': machine_info()}
    log('core benchmarks')
    report['core'] = run_core(settings)
    if ros:
        seconds = (3.0 if quick else 30.0) if seconds is None else seconds
        goals = (10 if quick else 50) if goals is None else goals
        hold = max(2.0, min(10.0, seconds / 5.0))
        report['ros'] = run_ros(method, seconds, goals, hold, log,
                                default_pinning() if cpus is None else cpus)
        report['machine']['rclpy'] = _version('ros-jazzy-rclpy', 'rclpy')
    else:
        report['ros'] = None
    try:
        report['machine']['load_average_end'] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    report['targets'] = targets(report)
    return report


def write_report(report: Dict[str, Any], out, as_json: bool) -> None:
    """Write the report as text or JSON."""
    if as_json:
        json.dump(report, out, indent=1)
        out.write('\n')
    else:
        out.write(format_report(report))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping bench`."""
    parser.add_argument('--json', action='store_true', help='the figures as JSON')
    parser.add_argument('--quick', action='store_true',
                        help='short runs (a smoke test; --ros streams for 3 s)')
    parser.add_argument('--ros', action='store_true',
                        help='also benchmark the installed trajectory_generator over DDS')
    parser.add_argument('--seconds', type=float, metavar='S',
                        help='length of the --ros moving stream (default 30, --quick 3)')
    parser.add_argument('--goals', type=int, metavar='N',
                        help='goals of the --ros latency benchmark (default 50, --quick 10)')
    parser.add_argument('--method', default=None,
                        help='--ros node profile+shaper (default damped_jerk+zv)')
    parser.add_argument('--no-pin', action='store_true',
                        help='--ros: leave the generator unpinned (default: its stream on '
                             'the first usable CPU, its planner on the second)')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """`bench`: timings of planning, sampling, replanning, the simulator (and the node)."""
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds >= 1.0):
        raise UsageError(f'--seconds must be finite and >= 1, got {args.seconds}')
    if args.goals is not None and args.goals < 1:
        raise UsageError(f'--goals must be >= 1, got {args.goals}')
    method = args.method or DEFAULT_ROS_METHOD
    MotionPlanner.from_method(method, JointLimits(1.0, 1.0, 1.0), [Mode(1.0, 0.0)])
    report = run(quick=args.quick, ros=args.ros, seconds=args.seconds, goals=args.goals,
                 method=method, log=lambda text: sys.stderr.write(f'bench: {text}\n'),
                 cpus=((), ()) if args.no_pin else None)
    write_report(report, out, args.json)
