"""
Trajectory points whose joint_trajectory_controller interpolation IS the motion.

A ros2_control joint_trajectory_controller (JTC) does not play the points of a trajectory: between
two consecutive points giving positions, velocities and accelerations it runs the quintic that
matches them at both ends, the cubic with positions and velocities only (hermite.py). A quintic
reproduces any polynomial of degree <= 5 exactly, a cubic any of degree <= 3. So
`controller_points` places the points of a multi-joint motion as follows.

- Every instant where a derivative of some joint's output may jump is a point: the events of
  each joint (ShapedMotion.event_times of the part of its schedule in effect, the instants where
  a replanned motion takes over, its end). One message has one time axis: the points are the
  union over the joints; events (of any joints) closer than MERGE share one point.
- Between a joint's own events its output is a polynomial plus c e^{-s t} (the damped_jerk
  exponential): |f^(d+1)| is monotone there (d the interpolation degree), so its largest value
  is one at an end, and the interpolation error bound (hermite.PEANO) gives the widest spacing
  that keeps the controller's interpolation within POSITION_ERROR of the joint's range of motion
  and LIMIT_ERROR of its velocity, acceleration and jerk limits. Polynomial pieces of degree
  <= d need no point inside. Added points are at least MIN_SPACING apart.
- The messages carry accelerations (quintic) unless every joint has an unbounded jerk limit and
  some joint's acceleration jumps (the cubic and trapezoid profiles): then only positions and
  velocities (cubic), whose interpolation lets the acceleration jump at the points.
- `time_from_start` is in integer nanoseconds (RESOLUTION): an event lands on its point up to
  half a nanosecond away (up to MERGE when merged). The point then carries the state of the
  piece on one side of the event (exact there); the piece on the other side misses it by
  d = (left - right) state at the point (d_a ~ the jerk's jump x the offset) and gets the
  polynomial correction that takes d back to zero over the joint's whole interval between its
  events (so the jerk it adds is ~9 d_a / that interval, not / one segment), on the side where
  the limits have the more room for it, shortened where it would move the position by more
  than CORRECTION_ERROR of the range of motion. At a joint's end the correction is always on
  the side before it: from its end on a joint rests exactly at its goal in every point.

What the controller's interpolation of the points (in exact arithmetic) then differs from the
motion by is bounded by `error_bound`: interpolation error plus corrections, per joint.

What remains is the arithmetic of doubles. A position in a message is rounded to its ulp, and
the controller computes each segment's coefficients in doubles from absolute positions: on a
segment of length h, rounding errors of a few ulp(|p|) move the interpolated acceleration by
~6 ulp / h^2 and the jerk by ~60-250 ulp / h^3 (1 ms, |p| ~ 1 rad: 5e-5 rad/s^3). No placement
avoids it where events of two joints fall closer than a millisecond (merging them would cost
more: the deviation grows with the distance moved). Measured (`vibration-shaping jtc-points`):
the auto case's jerk exceeds its limit by 3.5e-3 of it on a 27 us segment between events of
two joints; every other case of that benchmark holds it within 1e-7.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .hermite import CUBIC, END_PEAKS, interpolant, PEANO, QUINTIC
from .reference import derivatives_at
from .shaped_motion import ShapedMotion

POSITION_ERROR = 1e-8
"""Interpolation error allowed in position, relative to each joint's range of motion."""

CORRECTION_ERROR = 5e-8
"""Position error allowed to each correction (below), relative to the joint's range of motion."""

MIN_RANGE = 1e-3
"""Least range of motion (joint unit) the position errors are relative to: a joint that barely
moves (a goal replaced a moment after it was sent) is not held to 1e-8 of its micro-radians,
which would squeeze the corrections of its events into microseconds and break its limits."""

LIMIT_ERROR = 1e-7
"""Interpolation error allowed in velocity, acceleration and jerk, relative to each limit."""

RESOLUTION = 1e-9
"""Time resolution (s) of a trajectory message: builtin_interfaces/Duration has integer ns."""

MERGE = 2e-5
"""Events (of any joints) closer than this (s) share one point."""

MIN_SPACING = 1e-3
"""Points added between events are at least this far apart (s)."""

_ORDERS = 7  # derivatives 0..6: a piece's state at an event and its f^(4), f^(6)


@dataclass(frozen=True)
class ControllerPoints:
    """
    Points of a trajectory message for a joint_trajectory_controller.

    `offsets_ns` (n,) are the time_from_start values (integer ns, strictly increasing, the
    first 0), `times` (n,) the same instants on the motions' time axis (s); `positions`,
    `velocities` and `accelerations` have shape (n, joints); `accelerations` is None when the
    points are for cubic interpolation (`degree` 3, else 5). `error_bound` (4, joints) bounds
    the difference between the controller's interpolation of the points (exact arithmetic)
    and the motion: position, velocity, acceleration, jerk (inf where the interpolation's
    acceleration may jump), in the joints' units. `scale` (4, joints) is what the errors allowed
    are relative to: each joint's range of motion (at least MIN_RANGE) and its velocity,
    acceleration and jerk limits.
    """

    offsets_ns: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: Optional[np.ndarray]
    degree: int
    error_bound: np.ndarray
    scale: np.ndarray

    def relative_error_bound(self) -> np.ndarray:
        """Return the largest error_bound / scale over the joints: (4,) position .. jerk."""
        with np.errstate(invalid='ignore'):
            relative = np.where(np.isinf(self.scale), 0.0, self.error_bound / self.scale)
        return np.max(relative, axis=1, initial=0.0)


def schedule_derivatives(schedule: Sequence[ShapedMotion], times: ArrayLike, orders: int = 4,
                         left: bool = False, anchors: Optional[ArrayLike] = None) -> np.ndarray:
    """
    Evaluate a schedule: derivatives 0..orders-1 at `times` (s), shape (orders, n), exact.

    A schedule is a list of motions of one joint, each in effect from its valid_from on (the
    first one before that of the second). `left` and `anchors` choose the piece each time is
    evaluated on, as in MotionSampler.derivatives (a takeover instant belongs to the motion
    before it with `left`).
    """
    times = np.atleast_1d(np.asarray(times, dtype=float))
    anchors = times if anchors is None else np.atleast_1d(np.asarray(anchors, dtype=float))
    if len(schedule) == 1:
        return schedule[0].sampler.derivatives(times, orders, left, anchors)
    which = np.searchsorted([motion.valid_from for motion in schedule[1:]], anchors,
                            side='left' if left else 'right')
    values = np.empty((orders, len(times)))
    for index in np.unique(which):
        chosen = which == index
        values[:, chosen] = schedule[index].sampler.derivatives(times[chosen], orders, left,
                                                                anchors[chosen])
    return values


def schedule_events(schedule: Sequence[ShapedMotion], start: float) -> np.ndarray:
    """Instants after `start` where a derivative of the schedule may jump, sorted (s)."""
    events = []
    for index, motion in enumerate(schedule):
        low = start if index == 0 else max(start, motion.valid_from)
        high = schedule[index + 1].valid_from if index + 1 < len(schedule) else math.inf
        if high <= start:
            continue
        own = np.append(motion.event_times(), motion.end_time)
        events.append(own[(own > low) & (own < high) & (own <= motion.end_time)])
        if index and motion.valid_from > start:
            events.append([motion.valid_from])
    return np.unique(np.concatenate(events)) if events else np.zeros(0)


def _end_error(mismatch: np.ndarray, width: np.ndarray, degree: int) -> np.ndarray:
    """Bound (4, n) on derivatives 0..3 of the polynomial taking `mismatch` (3, n) to 0."""
    powers = width[None, None, :] ** (np.arange(3)[:, None, None] - np.arange(4)[None, :, None])
    with np.errstate(invalid='ignore', over='ignore'):
        return np.nan_to_num(np.einsum('mn,mk,mkn->kn', np.abs(mismatch), END_PEAKS[degree],
                                       powers), nan=np.inf)


class _Joint:
    """
    One joint: its intervals between events (whose ends are points) and what they carry.

    `bounds` are the indices of the event points that end its intervals (the message's first
    and last points among them); `first` and `last` its first and last own event at each (the
    point itself where it has none).
    """

    def __init__(self, schedule: Sequence[ShapedMotion], bounds: np.ndarray, first: np.ndarray,
                 last: np.ndarray, points: np.ndarray) -> None:
        self.schedule = schedule
        limits = [motion.limits for motion in schedule]
        self.limits = np.array([min(x.max_velocity for x in limits),
                                min(x.max_acceleration for x in limits),
                                min(x.max_jerk for x in limits)])
        self.bounds = bounds
        self.first, self.last = first, last
        self.times = points[bounds]
        # the pieces before (left) and after (right) each point, at the point
        self.left = schedule_derivatives(schedule, self.times, _ORDERS, left=True, anchors=first)
        self.right = schedule_derivatives(schedule, self.times, _ORDERS, anchors=last)
        self.widths = np.diff(self.times)
        span = np.concatenate([self.left[0], self.right[0]])
        self.range = max(float(np.max(span) - np.min(span)), MIN_RANGE)

    def acceleration_jumps(self) -> bool:
        """Whether the acceleration jumps at an event (beyond what its jerk and rounding do)."""
        before = schedule_derivatives(self.schedule, self.first, 4, left=True)
        after = schedule_derivatives(self.schedule, self.last, 4)
        # between the first and the last event of a cluster the jerk moves it too
        drift = np.maximum(np.abs(before[3]), np.abs(after[3])) * (self.last - self.first)
        jump = np.abs(before[2] - after[2]) - 2.0 * drift
        return bool(np.any(jump > 1e-9 * self.limits[1]))

    def settle(self, degree: int) -> None:
        """Choose the piece each point carries, the corrections, the bounds (`degree`)."""
        self.degree = degree
        left, right, widths = self.left, self.right, self.widths
        derivative = left[degree + 1, 1:], right[degree + 1, :-1]
        self.peak = np.maximum(np.abs(derivative[0]), np.abs(derivative[1]))  # |f^(d+1)|
        mismatch = left[:3] - right[:3]
        if degree == CUBIC:
            mismatch[2] = 0.0  # the accelerations are not in the message
        # A correction spans its interval, or less where that would move the position by more
        # than CORRECTION_ERROR: its end is then a point of its own.
        self.budget = CORRECTION_ERROR * self.range
        after = self._cost(mismatch, np.append(widths, np.inf), right[1:4])
        before = self._cost(-mismatch, np.insert(widths, 0, np.inf), left[1:4])
        use_left = after <= before
        use_left[0] = use_left[-1] = False  # the message's first point, the final rest
        # from the joint's end on it rests exactly (the correction goes before its end)
        use_left[self.last >= self.schedule[-1].end_time] = False
        self.state = np.where(use_left, left[:3], right[:3])
        self.start_fix = np.where(use_left, mismatch, 0.0)[:, :-1]  # at each interval start
        self.end_fix = np.where(use_left, 0.0, -mismatch)[:, 1:]  # ... and end
        self.start_width = self._capped(self.start_fix, widths)
        self.end_width = self._capped(self.end_fix, widths)

    def _capped(self, mismatch: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """Widths (<= `widths`) over which corrections of `mismatch` keep the position budget."""
        capped = widths.copy()
        peaks = END_PEAKS[self.degree][:, 0]
        with np.errstate(divide='ignore'):
            for m in (1, 2):
                size = np.abs(mismatch[m]) * peaks[m]
                capped = np.minimum(capped, (self.budget / (3.0 * size)) ** (1.0 / m))
        return capped

    def round_widths(self, resolution: float) -> np.ndarray:
        """Put the capped corrections' ends on the time grid; return them (s), new points."""
        starts, ends = self.times[:-1], self.times[1:]
        cap_start = self.start_width < self.widths
        cap_end = self.end_width < self.widths
        self.start_width = np.where(cap_start, np.maximum(
            resolution, np.round(self.start_width / resolution) * resolution), self.widths)
        self.end_width = np.where(cap_end, np.maximum(
            resolution, np.round(self.end_width / resolution) * resolution), self.widths)
        fix = (_end_error(self.start_fix, self.start_width, self.degree)
               + _end_error(self.end_fix, self.end_width, self.degree))
        self.fix_bound = np.max(fix, axis=1, initial=0.0)
        # Between a point and the events merged into it (more than a resolution away) the
        # interpolation runs the piece of one side: both jerks within the limit, their
        # difference within twice it, and its integrals over the window.
        window = np.max(np.maximum(self.times - self.first, self.last - self.times))
        if window > resolution:
            jerk = 2.0 * self.limits[2]
            self.fix_bound[1:] += jerk * np.array([window ** 2, window, 1.0])
        return np.concatenate([(starts + self.start_width)[cap_start],
                               (ends - self.end_width)[cap_end]])

    def _cost(self, mismatch: np.ndarray, widths: np.ndarray, values: np.ndarray) -> np.ndarray:
        """How much of the room left in v, a, j a correction of `mismatch` would take."""
        error = _end_error(mismatch, self._capped(mismatch, widths), self.degree)[1:]
        limits = self.limits[:, None]
        with np.errstate(invalid='ignore'):
            room = np.maximum(limits - np.abs(values), 0.0) + LIMIT_ERROR * limits
            ratio = np.nan_to_num(error / room, nan=0.0)  # nan: an unbounded limit
        return np.max(ratio, axis=0)

    def spacing(self) -> np.ndarray:
        """Return the widest distance (s) between points inside each interval (error bound)."""
        tolerances = np.concatenate([[POSITION_ERROR * self.range], LIMIT_ERROR * self.limits])
        count = 3 if self.degree == CUBIC else 4  # (the cubic's jerk is not bounded)
        widths = np.full(len(self.peak), np.inf)
        power = self.degree + 1
        with np.errstate(divide='ignore'):
            for k in range(count):
                if 0.0 < tolerances[k] < np.inf:
                    widths = np.minimum(widths, (tolerances[k] / (PEANO[self.degree][k]
                                                                  * self.peak))
                                        ** (1.0 / (power - k)))
        return widths

    def evaluate(self, times: np.ndarray, interval: np.ndarray) -> np.ndarray:
        """Position, velocity, acceleration at `times` inside `interval`: piece + corrections."""
        values = schedule_derivatives(self.schedule, times, 3)
        zero = np.zeros(len(times))
        for fix, widths, from_start in ((self.start_fix, self.start_width, True),
                                        (self.end_fix, self.end_width, False)):
            fix, widths = fix[:, interval], widths[interval]
            if not fix.any():
                continue
            # from the interval's start (or to its end), zero beyond its width
            if from_start:
                local = times - self.times[interval]
                coefficients = interpolant(self.degree, -fix[0], fix[1], fix[2], zero, zero,
                                           widths)
                coefficients[:, 0] = fix[0]
            else:
                local = times - (self.times[interval + 1] - widths)
                coefficients = interpolant(self.degree, fix[0], zero, zero, fix[1], fix[2],
                                           widths)
            within = (local >= 0.0) & (local <= widths)
            values[:, within] += derivatives_at(coefficients[within], local[within], 3)
        return values

    def interpolation_bound(self, interval: np.ndarray, spacing: np.ndarray) -> np.ndarray:
        """Bound (4,) on the interpolation error over segments of `spacing` in `interval`."""
        peak = self.peak[interval] if len(self.peak) else np.zeros(len(interval))
        powers = self.degree + 1 - np.arange(4)
        bound = PEANO[self.degree][:, None] * peak * spacing ** powers[:, None]
        if self.degree == CUBIC:
            bound[3] = np.inf
        return np.max(bound, axis=1, initial=0.0)


def _grid(schedules: Sequence[Sequence[ShapedMotion]], start: float, end: float,
          resolution: float):
    """Lay out the event points: (ticks, the joints with their intervals, clusters' last)."""
    own = [schedule_events(schedule, start) for schedule in schedules]
    own = [events[events <= end] for events in own]
    joined = np.concatenate([[start], *own, [end]])
    owner = np.concatenate([[-1], *[np.full(len(e), j) for j, e in enumerate(own)], [-1]])
    order = np.argsort(joined, kind='stable')
    joined, owner = joined[order], owner[order]
    cluster = np.concatenate([[0], np.cumsum(np.diff(joined) > MERGE)])
    count = int(cluster[-1]) + 1
    firsts = np.searchsorted(cluster, np.arange(count))
    lasts = np.searchsorted(cluster, np.arange(count), side='right') - 1
    ticks = np.rint((joined[firsts] - start) / resolution).astype(np.int64)
    ticks[0] = 0
    if count > 1:  # the final point: every joint at rest
        ticks[-1] = max(int(math.ceil((end - start) / resolution - 1e-6)), ticks[-2] + 1)
    points = start + ticks * resolution
    joints = []
    for j, schedule in enumerate(schedules):
        mine = np.flatnonzero(owner == j)
        bounds = np.unique(np.concatenate([[0, count - 1], cluster[mine]]))
        at = np.searchsorted(bounds, cluster[mine])
        first = np.full(len(bounds), np.inf)
        last = np.full(len(bounds), -np.inf)
        np.minimum.at(first, at, joined[mine])
        np.maximum.at(last, at, joined[mine])
        first = np.where(np.isfinite(first), first, points[bounds])
        last = np.where(np.isfinite(last), last, points[bounds])
        joints.append(_Joint(schedule, bounds, first, last, points))
    return ticks, joints, joined[lasts]


def controller_points(schedules: Sequence[Sequence[ShapedMotion]], start: float,
                      resolution: float = RESOLUTION) -> ControllerPoints:
    """
    Return the points, from `start` (s) until every joint rests, of a multi-joint motion.

    `schedules` has one schedule per joint (motions each in effect from its valid_from on).
    Points are at multiples of `resolution` after `start`: the first at `start`, the last at
    the first one where every joint rests at its goal (velocity and acceleration exactly 0).
    """
    schedules = [list(schedule) for schedule in schedules]
    end = max(start, max(schedule[-1].end_time for schedule in schedules))
    ticks, joints, cluster_ends = _grid(schedules, start, end, resolution)
    cubic = (all(math.isinf(joint.limits[2]) for joint in joints)
             and any(joint.acceleration_jumps() for joint in joints))
    degree = CUBIC if cubic else QUINTIC
    for joint in joints:
        joint.settle(degree)

    # Points inside the gaps between event points, where a piece needs them.
    gaps = np.diff(ticks) * resolution
    widest = np.full(len(gaps), np.inf)
    for joint in joints:
        inside = np.searchsorted(joint.bounds, np.arange(len(gaps)), side='right') - 1
        widest = np.minimum(widest, joint.spacing()[inside])
    with np.errstate(divide='ignore', invalid='ignore'):
        pieces = np.nan_to_num(np.ceil(gaps / widest), nan=1.0, posinf=1.0)
    pieces = np.maximum(1, np.minimum(pieces, gaps // MIN_SPACING)).astype(np.int64)
    added = pieces - 1
    gap = np.repeat(np.arange(len(gaps)), added)  # the gap of each added point
    rank = np.arange(len(gap)) - np.repeat(np.cumsum(added) - added, added) + 1
    extra = ticks[gap] + np.rint(rank / pieces[gap] * (ticks[gap + 1] - ticks[gap])
                                 ).astype(np.int64)
    caps = np.concatenate([joint.round_widths(resolution) for joint in joints])
    extra = np.concatenate([extra, np.rint((caps - start) / resolution).astype(np.int64)])
    # never among the events of a cluster (the piece there is the one after its last event)
    cluster = np.searchsorted(ticks, extra, side='right') - 1
    extra = extra[start + extra * resolution > cluster_ends[cluster] + resolution]
    all_ticks = np.union1d(ticks, extra)
    times = start + all_ticks * resolution
    segment = np.diff(times)
    base = np.searchsorted(ticks, all_ticks, side='right') - 1  # event point at or before

    states = np.empty((3, len(times), len(joints)))
    bound = np.zeros((4, len(joints)))
    for j, joint in enumerate(joints):
        interval = np.searchsorted(joint.bounds, base, side='right') - 1
        on_bound = np.zeros(len(times), dtype=bool)
        on_bound[np.searchsorted(all_ticks, ticks[joint.bounds])] = True
        states[:, on_bound, j] = joint.state
        states[:, ~on_bound, j] = joint.evaluate(times[~on_bound], interval[~on_bound])
        bound[:, j] = joint.interpolation_bound(interval[:-1], segment) + joint.fix_bound
    states[1:, -1, :] = 0.0  # at rest (exactly so in the motions; rounding aside)
    return ControllerPoints(offsets_ns=all_ticks, times=times, positions=states[0],
                            velocities=states[1],
                            accelerations=None if cubic else states[2], degree=degree,
                            error_bound=bound,
                            scale=np.array([[joint.range, *joint.limits] for joint in joints]).T)
