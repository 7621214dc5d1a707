"""
Shaping a given joint trajectory (a MoveIt plan): the trajectory in, a shaped motion out.

The input is a trajectory as a ros2_control joint_trajectory_controller (JTC) receives it (a
trajectory_msgs/JointTrajectory: joint names; points with time_from_start, positions, and
optionally velocities and accelerations). Between two points the JTC runs the quintic matching
p, v, a at both ends, the cubic matching p, v, or the straight line (hermite.py; ros2_controllers,
joint_trajectory_controller/src/trajectory.cpp, interpolate_between_points).
`trajectory_references` turns the points into exactly that interpolation: one
reference.PiecewiseReference per joint whose pieces ARE the controller's polynomials. Each
reference then goes through a filter chain (smoothing filter and input shaper, the machinery of
planned goals: methods.py, shaped_motion.py) and becomes a ShapedMotion.

Design:
- One common filter chain for all joints (default). A chain is linear and time-invariant: with
  the same chain on every joint the output is q*(t) = sum_i A_i (h * q)(t - t_i) for the
  vector of joint positions q, a weighted average of points of the input path over a window
  (the weights positive, sum 1). It leaves straight stretches of the path on their line, bends
  curved ones only by the curvature over the window, and keeps the joints' timing consistent.
  Different chains (`common_chain=False`: each joint its own, as planned goals use) average
  each joint over a different window: even a straight line in joint space leaves its line.
  The common chain holds every mode of every joint (multi-mode shaping: each joint also
  cancels the modes of the others, an arm's bending mode being excited by several joints); for
  the smoothed profiles its smoothing filter is tuned to the lowest mode and the shaper cancels
  the others.
- Validation (`validate_trajectory`) follows the JTC's validate_trajectory_msg
  (joint_trajectory_controller.cpp, default parameters) and adds what it leaves out but a
  shaped motion needs: no duplicate names, finite values, positions inside the bounds, no
  accelerations without velocities (the JTC then interpolates nothing), and a start at rest
  (the last point's velocity zero as the JTC asks, its acceleration too, and the first point's).
- Start: the output starts where the joints are. From rest, a trajectory whose first point is
  elsewhere (by more than `start_tolerance`) is joined by a planned transition: the straight
  line in joint space from the current positions to the first point, one ruckig profile for
  all joints (each joint's limits scaled by its share of the distance), shaped by the same
  chain; the trajectory follows when it ends, or at the first point's time_from_start if that
  is later (the JTC reaches the first point at that time). Joints that move are refused: the
  filters of a moving motion hold its history, which a function of the current state alone
  cannot continue.
- Limits: if the shaped output would break a velocity, acceleration or jerk limit (MoveIt's
  time parameterisation does not bound jerk), the trajectory (not the transition) is slowed by
  uniform time scaling, the fastest pace that holds every limit (`time_scale` >= 1 multiplies
  its durations). Position bounds do not depend on the pace: outside them it is refused.
  An output whose velocity or acceleration jumps (positions only; velocities without
  accelerations and no smoothing filter) is refused: no pace bounds it.
- Path deviation: see `path_deviation`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree

from .controller_points import controller_points, ControllerPoints
from .flexible_axis import FlexibleAxis
from .hermite import CUBIC, interpolant, LINEAR, QUINTIC
from .limits import JointLimits, Mode
from .methods import MotionPlanner, parse_method, shaped_modes, SMOOTHED_PROFILES
from .metrics import residual_amplitude
from .reference import derivatives_at, PiecewiseReference, ruckig_reference, State
from .shaped_motion import LIMIT_TOLERANCE, ReferencePlanner, ShapedMotion
from .shapers import Shaper, shaper_for_modes
from .smoothing import SmoothingFilter

FLOAT_EPSILON = float(np.finfo(np.float32).eps)
"""The JTC's tolerance on a zero velocity (std::numeric_limits<float>::epsilon())."""

START_TOLERANCE = 1e-9
"""Joints within this distance (joint unit) of the first point need no transition."""

SCALE_RESOLUTION = 1e-6
"""Relative resolution of the time scale found (the next faster pace breaks a limit)."""

DEFAULT_METHOD = 'damped_jerk+zv'
"""Method (profile + shaper) of the chain when none is given."""

_PEAK_SAMPLES = 12  # samples per interval between consecutive events (output_peaks)
_NEWTON_STEPS = 6
_DEVIATION_TOLERANCE = 1e-7  # joint unit: chord error allowed to the input polyline


class TrajectoryRefused(ValueError):
    """A trajectory that cannot be shaped; `reason` says why (for logs and diagnostics)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class TrajectoryPoint:
    """
    One point: time_from_start (s) and its fields, in the trajectory's joint order.

    An empty field is absent (as in trajectory_msgs/JointTrajectoryPoint).
    """

    time_from_start: float
    positions: Tuple[float, ...]
    velocities: Tuple[float, ...] = ()
    accelerations: Tuple[float, ...] = ()
    effort: Tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ('positions', 'velocities', 'accelerations', 'effort'):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        object.__setattr__(self, 'time_from_start', float(self.time_from_start))


@dataclass(frozen=True)
class JointTrajectory:
    """A trajectory_msgs/JointTrajectory without its header: joint names and points."""

    joint_names: Tuple[str, ...]
    points: Tuple[TrajectoryPoint, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, 'joint_names', tuple(str(n) for n in self.joint_names))
        object.__setattr__(self, 'points', tuple(self.points))

    @classmethod
    def from_message(cls, message: object) -> 'JointTrajectory':
        """
        Read a trajectory_msgs/JointTrajectory (any object of its shape; the header ignored).

        time_from_start is sec + nanosec 1e-9 (s); absent fields stay empty.
        """
        return cls(tuple(message.joint_names), tuple(
            TrajectoryPoint(point.time_from_start.sec + point.time_from_start.nanosec * 1e-9,
                            point.positions, point.velocities, point.accelerations,
                            point.effort) for point in message.points))

    @property
    def duration(self) -> float:
        """time_from_start of the last point (s)."""
        return self.points[-1].time_from_start if self.points else 0.0


@dataclass(frozen=True)
class JointModel:
    """
    A joint the trajectory drives: name, limits, modes (nodes' JointConfig has the same fields).

    `limits` must be given (the node's JointConfig with limits fits too).
    """

    name: str
    limits: JointLimits
    modes: Tuple[Mode, ...] = ()


@dataclass(frozen=True)
class Residual:
    """Residual vibration of one joint on its flexible model (envelopes at each motion's end)."""

    input_amplitude: float
    output_amplitude: float

    @property
    def percent(self) -> float:
        """Output residual in % of the input's (inf when the input leaves none)."""
        if self.input_amplitude == 0.0:
            return 0.0 if self.output_amplitude == 0.0 else math.inf
        return 100.0 * self.output_amplitude / self.input_amplitude


@dataclass(frozen=True)
class ShapedTrajectory:
    """
    The shaped trajectory, in the joints' order.

    `motions` are the joints' outputs; `references` what their chains filter (the transition,
    if any, then the time-scaled trajectory); `inputs` the trajectory as the JTC would run it
    (not scaled, from `start_time` + its first point's time_from_start). `time_scale` (>= 1)
    multiplies the trajectory's durations, `transition_duration` (s) is the joining move (0
    when none), `path_deviation` the largest distance (joint units) of the output path from
    the input path (function `path_deviation`).
    """

    joint_names: Tuple[str, ...]
    motions: Tuple[ShapedMotion, ...]
    references: Tuple[PiecewiseReference, ...]
    inputs: Tuple[PiecewiseReference, ...]
    joint_modes: Tuple[Tuple[Mode, ...], ...]
    method: str
    common_chain: bool
    time_scale: float
    transition_duration: float
    path_deviation: float = field(default=math.nan)

    @property
    def start_time(self) -> float:
        """When the output starts (s)."""
        return self.motions[0].start_time

    @property
    def end_time(self) -> float:
        """When every joint rests at the last point (s)."""
        return max(motion.end_time for motion in self.motions)

    @property
    def input_duration(self) -> float:
        """Duration of the input as the JTC runs it, from `start_time` (s)."""
        return max(reference.end_time for reference in self.inputs) - self.start_time

    @property
    def duration(self) -> float:
        """Duration of the output (s)."""
        return self.end_time - self.start_time

    def controller_points(self) -> ControllerPoints:
        """Points whose JTC interpolation is the output (core.controller_points)."""
        return controller_points([[motion] for motion in self.motions], self.start_time)

    def residuals(self, frequency_scale: float = 1.0) -> Tuple[Optional[Residual], ...]:
        """
        Residual vibration of each joint: output vs the input as the JTC runs it.

        Simulated exactly on the joint's flexible model (FlexibleAxis.from_modes of its modes,
        their frequencies x `frequency_scale`: a plant off the model the chain cancels;
        metrics.residual_amplitude); None for a joint without modes.
        """
        result = []
        for motion, reference, modes in zip(self.motions, self.inputs, self.joint_modes):
            if not modes:
                result.append(None)
                continue
            axis = FlexibleAxis.from_modes([mode.scaled(frequency_scale) for mode in modes])
            unshaped = ShapedMotion(reference, motion.planner, motion.limits,
                                    start_time=self.start_time)
            result.append(Residual(residual_amplitude(axis, unshaped),
                                   residual_amplitude(axis, motion)))
        return tuple(result)


# ------------------------------------------------------------------------------- validation
_SINGULAR = {'velocities': 'velocity', 'accelerations': 'acceleration'}


def _finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(value) for value in values)


def validate_trajectory(trajectory: JointTrajectory, joints: Sequence[JointModel]
                        ) -> Optional[str]:
    """
    Return why the trajectory cannot be shaped for `joints`, or None if it can.

    The JTC's rules (validate_trajectory_msg, default parameters): the joints named are
    exactly the controller's (any order); at least one point; times strictly increasing;
    positions for every joint, velocities and accelerations for every joint or none; no
    effort; the last velocity zero (within FLOAT_EPSILON). Added: no duplicate names, finite
    values, time_from_start >= 0, positions inside the bounds, no accelerations without
    velocities, the first point's velocities and accelerations and the last one's
    accelerations zero (within FLOAT_EPSILON).
    """
    names = trajectory.joint_names
    known = {joint.name: joint for joint in joints}
    if not names:
        return 'the trajectory names no joints'
    if len(set(names)) != len(names):
        return f'joint names repeat: {", ".join(names)}'
    for name in names:
        if name not in known:
            return f'unknown joint {name!r} (joints: {", ".join(known)})'
    if len(names) != len(known):
        missing = [name for name in known if name not in names]
        return f'the trajectory does not name joints {", ".join(missing)}'
    points = trajectory.points
    if not points:
        return 'the trajectory has no points'
    count = len(names)
    previous = -math.inf
    for index, point in enumerate(points):
        time = point.time_from_start
        if not math.isfinite(time) or time < 0.0:
            return f'point {index}: time_from_start {time} is not finite and >= 0'
        if time <= previous:
            return (f'times are not strictly increasing: point {index - 1} at {previous} s, '
                    f'point {index} at {time} s')
        previous = time
        for name, values, optional in (('positions', point.positions, False),
                                       ('velocities', point.velocities, True),
                                       ('accelerations', point.accelerations, True)):
            if not (optional and not values) and len(values) != count:
                return (f'point {index}: {len(values)} {name} for {count} joints')
            if not _finite(values):
                return f'point {index}: {name} are not all finite'
        if point.accelerations and not point.velocities:
            return f'point {index}: accelerations without velocities'
        if point.effort:
            return f'point {index}: effort is not supported'
        for name, position in zip(names, point.positions):
            limits = known[name].limits
            if ((limits.min_position is not None and position < limits.min_position)
                    or (limits.max_position is not None and position > limits.max_position)):
                return (f'point {index}: joint {name} position {position} outside '
                        f'[{limits.min_position}, {limits.max_position}]')
    for where, point, fields in (('first', points[0], ('velocities', 'accelerations')),
                                 ('last', points[-1], ('velocities', 'accelerations'))):
        for name_of_field in fields:
            for name, value in zip(names, getattr(point, name_of_field)):
                if abs(value) > FLOAT_EPSILON:
                    return (f'the {where} point is not at rest: joint {name} '
                            f'{_SINGULAR[name_of_field]} {value}')
    return None


# ------------------------------------------------------------------------------ references
def segment_degree(a: TrajectoryPoint, b: TrajectoryPoint) -> int:
    """Return the JTC's interpolation between `a` and `b`: QUINTIC, CUBIC or LINEAR."""
    if a.velocities and b.velocities:
        return QUINTIC if a.accelerations and b.accelerations else CUBIC
    return LINEAR


def trajectory_references(trajectory: JointTrajectory, joint_names: Sequence[str],
                          start_time: float = 0.0) -> List[PiecewiseReference]:
    """
    Return the JTC's interpolation of each joint (in `joint_names`' order), exactly.

    Breaks at start_time + time_from_start of every point; before the first point each joint
    rests at its first position, after the last at its last. A one-point trajectory rests.
    """
    order = [trajectory.joint_names.index(name) for name in joint_names]
    points = trajectory.points
    times = start_time + np.array([point.time_from_start for point in points])
    positions = np.array([point.positions for point in points])[:, order]
    if len(points) == 1:
        return [PiecewiseReference.at_rest(float(p), float(times[0])) for p in positions[0]]
    rows = np.zeros((len(points) - 1, len(order), 6))
    zero = np.zeros(len(order))
    for index, (a, b) in enumerate(zip(points[:-1], points[1:])):
        degree = segment_degree(a, b)
        v0, v1, a0, a1 = zero, zero, zero, zero
        if degree != LINEAR:
            v0, v1 = np.array(a.velocities)[order], np.array(b.velocities)[order]
        if degree == QUINTIC:
            a0, a1 = np.array(a.accelerations)[order], np.array(b.accelerations)[order]
        rows[index] = interpolant(degree, positions[index + 1] - positions[index], v0, a0,
                                  v1, a1, times[index + 1] - times[index])
    rows[:, :, 0] += positions[:-1] - positions[0]
    return [PiecewiseReference(times, rows[:, j], float(positions[0, j]),
                               float(positions[-1, j])) for j in range(len(order))]


def _jumps(reference: PiecewiseReference) -> Tuple[float, float]:
    """Largest |jump| of velocity and of acceleration at the breaks (rest outside)."""
    widths = np.diff(reference.breaks)
    ends = derivatives_at(reference.coefficients, widths, 3)[1:]          # (2, pieces)
    starts = np.array([reference.coefficients[:, 1], 2.0 * reference.coefficients[:, 2]])
    left = np.concatenate([np.zeros((2, 1)), ends], axis=1)
    right = np.concatenate([starts, np.zeros((2, 1))], axis=1)
    jumps = np.max(np.abs(right - left), axis=1)
    return float(jumps[0]), float(jumps[1])


# ---------------------------------------------------------------------------------- chains
@dataclass(frozen=True)
class _Chain:
    """One joint's filter chain and the limits and replan planner of its output."""

    smoothing: Optional[SmoothingFilter]
    shaper: Shaper
    planner: ReferencePlanner
    limits: JointLimits


def chain_modes(modes: Sequence[Sequence[Mode]]) -> Tuple[Mode, ...]:
    """Every mode of every joint once, lowest frequency first (the common chain's modes)."""
    unique = {(mode.frequency_hz, mode.damping): mode for group in modes for mode in group}
    return tuple(unique[key] for key in sorted(unique))


def _chains(profile: str, shaper: str, joints: Sequence[JointModel], common: bool,
            periods: int, vtol: float) -> List[_Chain]:
    """Return the chain of each joint: the common one (all modes) or its own."""
    everything = chain_modes([joint.modes for joint in joints])
    chains = []
    for joint in joints:
        modes = everything if common else tuple(joint.modes)
        planner = MotionPlanner(profile, joint.limits, modes, shaper, vtol)
        smoothing = None
        if profile in SMOOTHED_PROFILES:
            smoothing = SmoothingFilter.for_mode(modes[0], periods, profile == 'damped_jerk')
        chains.append(_Chain(smoothing, shaper_for_modes(shaper, shaped_modes(profile, modes),
                                                         vtol),
                             planner.reference_planner(), planner.output_limits))
    return chains


def _check_continuity(references: Sequence[PiecewiseReference], chains: Sequence[_Chain],
                      names: Sequence[str]) -> None:
    """Refuse an output whose velocity jumps, or whose acceleration jumps under a jerk limit."""
    for name, reference, chain in zip(names, references, chains):
        limits = chain.limits
        velocity, acceleration = _jumps(reference)
        velocity_jumps = velocity > LIMIT_TOLERANCE * limits.max_velocity
        acceleration_jumps = acceleration > LIMIT_TOLERANCE * limits.max_acceleration
        hint = ('the trajectory gives positions only (the JTC interpolates straight lines)'
                if velocity_jumps else 'the trajectory gives no accelerations (cubic '
                'interpolation)')
        if velocity_jumps and chain.smoothing is None:
            raise TrajectoryRefused(f'joint {name}: the shaped velocity would jump by '
                                    f'{velocity:.3g}: {hint}; send velocities and '
                                    f'accelerations')
        output_jumps = acceleration_jumps if chain.smoothing is None else velocity_jumps
        if output_jumps and math.isfinite(limits.max_jerk):
            raise TrajectoryRefused(f'joint {name}: the shaped acceleration would jump '
                                    f'(unbounded jerk): {hint}; send velocities and '
                                    f'accelerations, or use a smoothed profile '
                                    f'({", ".join(SMOOTHED_PROFILES)})')


# --------------------------------------------------------------------------------- peaks
def output_peaks(motion: ShapedMotion) -> Tuple[np.ndarray, Tuple[float, float]]:
    """
    Return the peak |v|, |a|, |j| (3,) and the position range (low, high) of a motion.

    On each interval of its sampler (MotionSampler: between consecutive event times, one
    analytic piece, polynomial plus the exponential of damped_jerk) the output is sampled at
    _PEAK_SAMPLES instants, its ends included (each piece evaluated up to its ends: both
    one-sided limits at an event), and every sampled local extremum is refined by Newton's
    method on the next derivative (an extremum is a root of it), within its neighbouring
    samples. Jumps themselves are not seen (_check_continuity refuses them).
    """
    sampler = motion.sampler
    starts, ends = sampler.intervals()
    keep = ends > starts
    starts, ends = starts[keep], ends[keep]
    if not len(starts):
        return np.zeros(3), (motion.goal, motion.goal)
    centres = 0.5 * (starts + ends)
    unit = np.linspace(0.0, 1.0, _PEAK_SAMPLES)
    grid = starts[:, None] + (ends - starts)[:, None] * unit[None, :]  # (intervals, samples)
    anchors = np.repeat(centres, _PEAK_SAMPLES)
    values = sampler.derivatives(grid.ravel(), 6, anchors=anchors).reshape(6, *grid.shape)
    peaks = np.zeros(3)
    low, high = float(np.min(values[0])), float(np.max(values[0]))
    for order in range(4):
        g = values[order]
        slope = np.diff(g, axis=1)
        rows, columns = np.nonzero(slope[:, :-1] * slope[:, 1:] <= 0.0)  # interior extrema
        columns = columns + 1
        sampled = g[rows, columns]
        if order:
            keep = np.abs(sampled) >= 0.5 * np.max(np.abs(g))
        else:  # near the lowest or the highest position
            span = 0.25 * (high - low)
            keep = (sampled - low <= span) | (high - sampled <= span)
        rows, columns = rows[keep], columns[keep]
        refined = grid[rows, columns]
        lower, upper = grid[rows, columns - 1], grid[rows, columns + 1]
        found = np.zeros(0)
        for _ in range(_NEWTON_STEPS if len(refined) else 0):
            state = sampler.derivatives(refined, 6, anchors=centres[rows])
            found = state[order]
            with np.errstate(divide='ignore', invalid='ignore'):
                step = np.where(state[order + 2] != 0.0, state[order + 1] / state[order + 2],
                                0.0)
            refined = np.clip(refined - step, lower, upper)
        if len(refined):
            found = np.concatenate([found, sampler.derivatives(refined, 6,
                                                               anchors=centres[rows])[order]])
        if order:
            peaks[order - 1] = max(float(np.max(np.abs(g))),
                                   float(np.max(np.abs(found), initial=0.0)))
        elif len(found):
            low, high = min(low, float(np.min(found))), max(high, float(np.max(found)))
    return peaks, (low, high)


def limit_ratio(motion: ShapedMotion) -> float:
    """
    Return max_k (peak_k / (limit_k (1 + LIMIT_TOLERANCE)))^(1/k) over v, a, j (k = 1, 2, 3).

    At most 1 when every limit holds. A time scaling by f multiplies the reference's peaks by
    f, f^2, f^3: this ratio about by f.
    """
    peaks, _ = output_peaks(motion)
    limits = np.array(motion.limits.as_tuple()) * (1.0 + LIMIT_TOLERANCE)
    with np.errstate(divide='ignore'):
        ratios = np.where(np.isinf(limits), 0.0, peaks / limits)
    return float(np.max(ratios ** (1.0 / np.arange(1, 4))))


def _position_violation(motion: ShapedMotion, name: str) -> Optional[str]:
    """Return the position bound the output leaves, or None (not a matter of pace)."""
    _, (low, high) = output_peaks(motion)
    limits = motion.limits
    margin = LIMIT_TOLERANCE * max(1.0, abs(low), abs(high))
    if limits.min_position is not None and low < limits.min_position - margin:
        return f'joint {name}: the path reaches {low:.6g} < min_position {limits.min_position}'
    if limits.max_position is not None and high > limits.max_position + margin:
        return f'joint {name}: the path reaches {high:.6g} > max_position {limits.max_position}'
    return None


# ------------------------------------------------------------------------------ transition
def transition(current: Sequence[float], first: Sequence[float],
               limits: Sequence[JointLimits], start_time: float = 0.0
               ) -> List[PiecewiseReference]:
    """
    Return the straight line in joint space from rest at `current` to rest at `first`.

    q_j(t) = current_j + d_j s(t), d = first - current, with s the time-optimal ruckig move
    of a unit from 0 to 1 under the tightest of the joints' limits over |d_j| (so each joint
    holds its own limits); every joint starts and ends together.
    """
    distance = np.asarray(first, dtype=float) - np.asarray(current, dtype=float)
    moving = np.abs(distance) > 0.0
    if not moving.any():
        return [PiecewiseReference.at_rest(float(p), start_time) for p in first]
    share = np.abs(distance[moving])
    table = np.array([joint.as_tuple() for joint, m in zip(limits, moving) if m])
    unit = ruckig_reference((0.0, 0.0, 0.0), 1.0, *(np.min(table / share[:, None], axis=0)),
                            start_time)
    return [PiecewiseReference(unit.breaks, unit.coefficients * d, float(c), float(f))
            for c, f, d in zip(current, first, distance)]


# ---------------------------------------------------------------------------------- shaping
def _motion(reference: PiecewiseReference, joined: Optional[PiecewiseReference],
            chain: _Chain, factor: float) -> ShapedMotion:
    """Return a joint's motion from 0: its trajectory `factor` x as fast, after `joined`."""
    reference = reference.time_scaled(factor) if factor != 1.0 else reference
    if joined is not None:
        reference = joined.followed_by(reference)
    return ShapedMotion(reference, chain.planner, chain.limits, chain.smoothing, chain.shaper,
                        start_time=0.0)


def fastest_factor(ratio: Callable[[float], float], high: float = 1.0,
                   high_value: Optional[float] = None, resolution: float = SCALE_RESOLUTION,
                   iterations: int = 60) -> float:
    """
    Return the largest f in (0, high] with ratio(f) <= 1 (within `resolution` of f).

    `ratio(f)` grows about linearly in f (limit_ratio), so high / ratio(high) is a close first
    guess; the bracket [feasible, infeasible] is then closed by regula falsi with the
    Illinois modification. Feasibility is taken to be monotone in f (slower never breaks what
    faster holds). `high_value` is ratio(high) when known. Raises RuntimeError if no pace
    down to 1e-6 x `high` holds.
    """
    high_value = ratio(high) if high_value is None else high_value
    if high_value <= 1.0:
        return high
    floor = 1e-6 * high
    low, low_value = high / high_value, math.inf
    for _ in range(iterations):
        if not (math.isfinite(low) and low > floor):
            break
        low_value = ratio(low)
        if low_value <= 1.0:
            break
        high, high_value = low, low_value
        low = low / low_value * (1.0 - 1e-3)
    if not low_value <= 1.0:
        raise RuntimeError('no time scaling of the trajectory holds the limits')
    side = 0
    for _ in range(iterations):
        if high - low <= resolution * high:
            break
        middle = (low * (high_value - 1.0) - high * (low_value - 1.0)) / (high_value - low_value)
        inset = 0.01 * (high - low)  # strictly inside, so the bracket always shrinks
        middle = min(max(middle, low + inset), high - inset)
        value = ratio(middle)
        if value <= 1.0:
            low, low_value = middle, value
            if side < 0:
                high_value = 1.0 + 0.5 * (high_value - 1.0)
            side = -1
        else:
            high, high_value = middle, value
            if side > 0:
                low_value = 1.0 + 0.5 * (low_value - 1.0)
            side = 1
    return low


def _fastest_for_all(ratios: Sequence[Callable[[float], float]]) -> float:
    """
    Return the largest f in (0, 1] that every joint's ratio holds.

    The joints' motions are independent given f: the answer is the smallest of the joints'
    own; the joints are searched from the one that looks slowest, the others only checked
    at the pace found (and searched from there if it is too fast for them).
    """
    at_one = [ratio(1.0) for ratio in ratios]
    factor = 1.0
    for index in np.argsort([-value for value in at_one]):
        value = at_one[index] if factor == 1.0 else ratios[index](factor)
        if value > 1.0:
            factor = fastest_factor(ratios[index], factor, value)
    return factor


def shape_trajectory(trajectory: JointTrajectory, joints: Sequence[JointModel],
                     method: str = DEFAULT_METHOD,
                     current_states: Optional[Sequence[State]] = None,
                     start_time: float = 0.0, common_chain: bool = True, periods: int = 1,
                     vtol: float = 0.05, start_tolerance: float = START_TOLERANCE
                     ) -> ShapedTrajectory:
    """
    Shape `trajectory` for `joints` (their order is the output's) with `method`'s chain.

    `method` is 'profile[+shaper]' (methods.PROFILES, not 'auto'): jerk_limited and
    damped_jerk give the chain a smoothing filter of `periods` damped periods of its first
    mode (the box, the truncated exponential), the others none; the shaper (`vtol` for the EI
    family) cancels the chain's other modes. `common_chain`: one chain with every joint's
    modes (chain_modes) for all joints, else each joint's own modes.

    `current_states` are the joints' (position, velocity, acceleration) at `start_time`, all
    at rest (within FLOAT_EPSILON), or None: the output then starts at the first point. The
    output starts at `start_time` (s): with a transition (the first point more than
    `start_tolerance` away), the straight line to the first point, then the trajectory from
    the end of the line or from start_time + the first point's time_from_start, the later;
    without one, the trajectory's point i at start_time + its time_from_start (times the
    time scale after the first point). Raises TrajectoryRefused (a ValueError) with the
    reason for a trajectory that cannot be shaped, ValueError for a bad method or a wrong
    number of states.
    """
    reason = validate_trajectory(trajectory, joints)
    if reason is not None:
        raise TrajectoryRefused(reason)
    profile, shaper = parse_method(method)
    names = tuple(joint.name for joint in joints)
    if profile in SMOOTHED_PROFILES and not any(joint.modes for joint in joints):
        raise ValueError(f'profile {profile} needs a mode')
    chains = _chains(profile, shaper, joints, common_chain, periods, vtol)
    # Built from time 0 and delayed at the end: one-sided offsets and rounding are those of
    # small times, not of ROS times.
    inputs = trajectory_references(trajectory, names)
    _check_continuity(inputs, chains, names)
    first = [reference.first_position for reference in inputs]
    joined = None
    offset = 0.0
    if current_states is not None:
        if len(current_states) != len(joints):
            raise ValueError(f'{len(current_states)} current states for {len(joints)} joints')
        for name, state in zip(names, current_states):
            if not all(math.isfinite(x) for x in state):
                raise TrajectoryRefused(f'joint {name}: its current state {state} is not finite')
            if abs(state[1]) > FLOAT_EPSILON or abs(state[2]) > FLOAT_EPSILON:
                raise TrajectoryRefused(f'joint {name} is moving (velocity {state[1]:.3g}, '
                                        f'acceleration {state[2]:.3g}): a trajectory is '
                                        f'shaped from rest')
        current = [float(state[0]) for state in current_states]
        if any(abs(c - f) > start_tolerance for c, f in zip(current, first)):
            for joint, position in zip(joints, current):
                try:
                    joint.limits.check_position(position)
                except ValueError as error:
                    raise TrajectoryRefused(f'joint {joint.name}: {error}') from None
            joined = transition(current, first, [chain.limits for chain in chains])
            length = max(reference.end_time for reference in joined)
            offset = max(0.0, length - trajectory.points[0].time_from_start)
    references = [replace(r, breaks=r.breaks + offset) for r in inputs] if offset else inputs
    built: Dict[Tuple[int, float], ShapedMotion] = {}  # (joint, factor): each built once

    def motion_of(index: int, factor: float) -> ShapedMotion:
        if (index, factor) not in built:
            built[index, factor] = _motion(references[index],
                                           None if joined is None else joined[index],
                                           chains[index], factor)
        return built[index, factor]

    try:
        factor = _fastest_for_all([lambda f, index=index: limit_ratio(motion_of(index, f))
                                   for index in range(len(joints))])
    except RuntimeError as error:
        raise TrajectoryRefused(str(error)) from None
    motions = [motion_of(index, factor) for index in range(len(joints))]
    for name, motion in zip(names, motions):
        violation = _position_violation(motion, name)
        if violation is not None:
            raise TrajectoryRefused(violation)
    path = [motion.reference for motion in motions]
    deviation = path_deviation(motions, path)
    if start_time:
        motions = [motion.delayed(start_time) for motion in motions]
        path = [motion.reference for motion in motions]
        inputs = [replace(r, breaks=r.breaks + start_time) for r in inputs]
    return ShapedTrajectory(names, tuple(motions), tuple(path), tuple(inputs),
                            tuple(tuple(joint.modes) for joint in joints), method,
                            common_chain, 1.0 / factor,
                            max(r.end_time for r in joined) if joined else 0.0, deviation)


# -------------------------------------------------------------------------- path deviation
def _curve_samples(references: Sequence[PiecewiseReference], tolerance: float) -> np.ndarray:
    """
    Points (n, joints) of the input path, close enough that its polyline is within `tolerance`.

    The chord between samples h apart is within h^2 A / 8 of the curve (A the largest joint
    space |q''|, bounded by the root sum square of each joint's peak |acceleration|).
    """
    start = min(reference.start_time for reference in references)
    end = max(reference.end_time for reference in references)
    breaks = np.unique(np.concatenate([reference.breaks for reference in references]))
    coarse = np.union1d(np.linspace(start, end, 4001), breaks)
    peaks = [float(np.max(np.abs(reference.evaluate(coarse, 2)))) for reference in references]
    accelerations = [max(peak, 1e-12) * 1.5 for peak in peaks]  # (sampled: with margin)
    step = math.sqrt(8.0 * tolerance / math.sqrt(sum(a * a for a in accelerations)))
    count = max(2, int(math.ceil((end - start) / step)) + 1)
    times = np.union1d(np.linspace(start, end, count), breaks)
    return np.stack([reference.evaluate(times) for reference in references], axis=1)


class _Polyline:
    """Distances from points to a polyline (n, joints): exact for the polyline."""

    def __init__(self, vertices: np.ndarray) -> None:
        self.vertices = vertices
        self.tree = cKDTree(vertices)
        self.longest = float(np.max(np.linalg.norm(np.diff(vertices, axis=0), axis=1),
                                    initial=0.0))

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Distance of every point (m, joints) to the polyline."""
        nearest, _ = self.tree.query(points)
        # every vertex of the segment holding the nearest point is within this radius
        radius = nearest + self.longest + 1e-12
        candidates = self.tree.query_ball_point(points, radius)
        owner = np.repeat(np.arange(len(points)), [len(c) for c in candidates])
        vertex = np.concatenate([np.asarray(c, dtype=int) for c in candidates])
        result = nearest.copy()
        last = len(self.vertices) - 1
        for first in (np.maximum(vertex - 1, 0), vertex):
            second = np.minimum(first + 1, last)
            a, b = self.vertices[first], self.vertices[second]
            p = points[owner]
            direction = b - a
            length = np.einsum('ij,ij->i', direction, direction)
            with np.errstate(divide='ignore', invalid='ignore'):
                u = np.clip(np.einsum('ij,ij->i', p - a, direction) / length, 0.0, 1.0)
            u = np.where(length > 0.0, u, 0.0)
            gap = np.linalg.norm(p - a - u[:, None] * direction, axis=1)
            np.minimum.at(result, owner, gap)
        return result


def path_deviation(outputs: Sequence[ShapedMotion], references: Sequence[PiecewiseReference],
                   tolerance: float = _DEVIATION_TOLERANCE) -> float:
    """
    Return the largest distance of the output path from the input path, in joint space.

    D = max_t min_tau |q*(t) - q(tau)|, with |.| the Euclidean norm over the joints (in their
    units), q* the outputs (one per joint) and q the references (the input path, as geometric
    curves: the instants need not match, the shaped path runs later). It is the directed
    Hausdorff distance from the output path to the input path: how far the joints stray from
    the path they were given. The input path is a polyline of its points within `tolerance`
    of the curve; the output is sampled at its events and densely between them, and the
    largest sampled distances are refined by a bounded scalar search; so D is exact within
    `tolerance` (plus the refinement's 1e-10 s).
    """
    polyline = _Polyline(_curve_samples(references, tolerance))
    start = min(motion.start_time for motion in outputs)
    end = max(motion.end_time for motion in outputs)
    events = np.unique(np.concatenate([motion.event_times() for motion in outputs]))
    inside = events[(events >= start) & (events <= end)]
    times = np.union1d(np.linspace(start, end, 4001), inside)

    def positions(instants: ArrayLike) -> np.ndarray:
        instants = np.atleast_1d(np.asarray(instants, dtype=float))
        return np.stack([motion.sampler.derivatives(instants, 1)[0] for motion in outputs],
                        axis=1)

    distance = polyline.distances(positions(times))
    best = float(np.max(distance))
    # refine around the largest local maxima of the sampled distance
    interior = np.flatnonzero((distance[1:-1] >= distance[:-2])
                              & (distance[1:-1] >= distance[2:])) + 1
    interior = interior[np.argsort(distance[interior])[::-1][:4]]
    for index in interior:
        found = minimize_scalar(lambda t: -float(polyline.distances(positions(t))[0]),
                                bounds=(times[index - 1], times[index + 1]),
                                method='bounded', options={'xatol': 1e-10})
        best = max(best, -float(found.fun))
    return best
