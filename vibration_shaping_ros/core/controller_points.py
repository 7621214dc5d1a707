"""
Trajectory points whose joint_trajectory_controller interpolation IS the motion.

A ros2_control joint_trajectory_controller (JTC) does not play the points of a trajectory: between
two consecutive points giving positions, velocities and accelerations it runs the quintic that
matches them at both ends, the cubic with positions and velocities only (hermite.py). A quintic
reproduces any polynomial of degree <= 5 exactly, a cubic any of degree <= 3. So
`controller_points` places the points of a multi-joint motion as follows.

- Every instant where a derivative of some joint's output may jump is a point: the events of
  each joint (ShapedMotion.event_times of the part of its schedule in effect, as its sampler
  keeps them: moved with the intervals by a delay; the instants where a replanned motion takes
  over, its end). One message has one time axis: the points are the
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
the auto case's jerk exceeds its limit by 1.7e-3 of it on a 27 us segment between events of
two joints (a figure of the rounding: 3.5e-3 with the same points from an earlier version's
arithmetic); every other case of that benchmark holds it within 1e-7.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .hermite import CUBIC, END_PEAKS, interpolant, PEANO, polynomial_derivatives, QUINTIC
from .sampler import Pieces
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
_EXPONENTS = np.arange(3)[:, None] - np.arange(4)[None, :] + 3  # _end_error's powers, [m, k]
_LARGEST = np.finfo(float).max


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


def schedule_pieces(schedule: Sequence[ShapedMotion]) -> Pieces:
    """
    Return a schedule as one Pieces: each motion's from its valid_from on.

    A schedule is a list of motions of one joint, each in effect from its valid_from on (the
    first one before that of the second): a takeover instant belongs to the motion after it
    (to the one before it, evaluated with `left`).
    """
    if len(schedule) == 1:
        return schedule[0].sampler.pieces()
    lows = [-math.inf] + [motion.valid_from for motion in schedule[1:]]
    highs = lows[1:] + [math.inf]
    return Pieces.joined([motion.sampler.pieces().part(low, high)
                          for motion, low, high in zip(schedule, lows, highs) if high > low])


def schedule_derivatives(schedule: Sequence[ShapedMotion], times: ArrayLike, orders: int = 4,
                         left: bool = False, anchors: Optional[ArrayLike] = None) -> np.ndarray:
    """
    Evaluate a schedule: derivatives 0..orders-1 at `times` (s), shape (orders, n), exact.

    `left` and `anchors` choose the piece each time is evaluated on, as in
    MotionSampler.derivatives (see schedule_pieces).
    """
    return schedule_pieces(schedule).derivatives(times, orders, left, anchors)


def _schedule_events(schedule: Sequence[ShapedMotion], start: float) -> List[ArrayLike]:
    """Return schedule_events' instants in parts, unsorted (an instant may repeat)."""
    events: List[ArrayLike] = []
    for index, motion in enumerate(schedule):
        low = start if index == 0 else max(start, motion.valid_from)
        high = schedule[index + 1].valid_from if index + 1 < len(schedule) else math.inf
        if high <= start:
            continue
        # its events in (low, high) up to its end (sorted: bisections), and the end
        end = motion.end_time
        own = motion.sampler.events
        events.append(own[np.searchsorted(own, low, side='right'):
                          min(np.searchsorted(own, high, side='left'),
                              np.searchsorted(own, end, side='right'))])
        if low < end < high:
            events.append([end])
        if index and motion.valid_from > start:
            events.append([motion.valid_from])
    return events


def schedule_events(schedule: Sequence[ShapedMotion], start: float) -> np.ndarray:
    """Instants after `start` where a derivative of the schedule may jump, sorted (s)."""
    events = _schedule_events(schedule, start)
    return np.unique(np.concatenate(events)) if events else np.zeros(0)


def _end_error(mismatch: np.ndarray, width: np.ndarray, degree: int) -> np.ndarray:
    """Bound (4, n) on derivatives 0..3 of the polynomial taking `mismatch` (3, n) to 0."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        inverse = 1.0 / width
        squared = inverse * inverse
        # width ** (m - k) for m - k = -3..2, then [m, k]
        powers = np.stack([squared * inverse, squared, inverse, np.ones_like(width), width,
                           width * width])[_EXPONENTS]
        bound = np.einsum('mn,mk,mkn->kn', np.abs(mismatch), END_PEAKS[degree], powers)
        # nan (0 x inf) -> inf, an overflow to inf -> the largest float
        return np.where(np.isnan(bound), np.inf, np.minimum(bound, _LARGEST))


class _Joints:
    """
    Every joint: its intervals between its events (whose ends are points), what they carry.

    One flat array for all joints (numpy passes over all of them at once): the joints' event
    points are `entries`, grouped by joint (`joint`, in order), each the index `bounds` of
    its point (every joint's first and last are the message's) with `first` and `last` its
    first and last own event there (the point itself where it has none). A joint's
    consecutive entries bound its intervals (`starts`: the entry each begins at).
    """

    def __init__(self, schedules: Sequence[Sequence[ShapedMotion]], joint: np.ndarray,
                 bounds: np.ndarray, first: np.ndarray, last: np.ndarray,
                 points: np.ndarray) -> None:
        count = len(schedules)
        parts = [schedule_pieces(schedule) for schedule in schedules]
        self.pieces = Pieces.joined(parts)
        self._parts = parts
        self._offsets = np.cumsum([0] + [len(part.breaks) for part in parts])[:-1]
        self.limits = np.array([[min(motion.limits.max_velocity for motion in schedule),
                                 min(motion.limits.max_acceleration for motion in schedule),
                                 min(motion.limits.max_jerk for motion in schedule)]
                                for schedule in schedules]).T  # (3, joints)
        self.end_times = np.array([schedule[-1].end_time for schedule in schedules])
        self.joint, self.bounds = joint, bounds
        self.first, self.last = first, last
        self.times = points[bounds]
        self.slices = np.searchsorted(joint, np.arange(count + 1))  # each joint's entries
        self.starts = np.flatnonzero(joint[1:] == joint[:-1])  # (the entry after: its end)
        self.interval_joint = joint[self.starts]
        # the pieces before (left) and after (right) each point, at the point
        both = self.derivatives(np.concatenate([self.times, self.times]), _ORDERS,
                                np.concatenate([first, last]), both_sides=True)
        self.left, self.right = both[:, :len(bounds)], both[:, len(bounds):]
        self.widths = self.times[self.starts + 1] - self.times[self.starts]
        firsts = self.slices[:-1]
        span = (np.maximum.reduceat(np.maximum(self.left[0], self.right[0]), firsts)
                - np.minimum.reduceat(np.minimum(self.left[0], self.right[0]), firsts))
        self.range = np.maximum(span, MIN_RANGE)

    def derivatives(self, times: np.ndarray, orders: int, anchors: np.ndarray,
                    left: bool = False, joints: Optional[np.ndarray] = None,
                    both_sides: bool = False) -> np.ndarray:
        """
        Evaluate the joints' schedules at `times` on the pieces of `anchors`: (orders, n).

        Each time is of the entry's joint (of `joints`, grouped in order, if given); with
        `both_sides`, the first half from the left, the second from the right.
        """
        slices = self.slices if joints is None else np.searchsorted(
            joints, np.arange(len(self._parts) + 1))
        index = np.empty(len(anchors), dtype=np.intp)
        halves = ((0, True), (len(anchors) // 2, False)) if both_sides else ((0, left),)
        for shift, side in halves:
            for j, part in enumerate(self._parts):
                low, high = slices[j] + shift, slices[j + 1] + shift
                index[low:high] = part.locate(anchors[low:high], side) + self._offsets[j]
        return self.pieces.evaluate(index, times, orders)

    def acceleration_jumps(self) -> bool:
        """Whether the acceleration jumps at an event (beyond what its jerk and rounding do)."""
        before = self.derivatives(self.first, 4, self.first, left=True)
        after = self.derivatives(self.last, 4, self.last)
        # between the first and the last event of a cluster the jerk moves it too
        drift = np.maximum(np.abs(before[3]), np.abs(after[3])) * (self.last - self.first)
        jump = np.abs(before[2] - after[2]) - 2.0 * drift
        return bool(np.any(jump > 1e-9 * self.limits[1][self.joint]))

    def settle(self, degree: int) -> None:
        """Choose the piece each point carries, the corrections, the bounds (`degree`)."""
        self.degree = degree
        left, right, widths, starts = self.left, self.right, self.widths, self.starts
        derivative = left[degree + 1, starts + 1], right[degree + 1, starts]
        self.peak = np.maximum(np.abs(derivative[0]), np.abs(derivative[1]))  # |f^(d+1)|
        mismatch = left[:3] - right[:3]
        if degree == CUBIC:
            mismatch[2] = 0.0  # the accelerations are not in the message
        # A correction spans its interval, or less where that would move the position by more
        # than CORRECTION_ERROR: its end is then a point of its own.
        self.budget = CORRECTION_ERROR * self.range[self.joint]  # per entry
        # the cost of the correction after each point (carrying the left piece), then before
        count = len(self.joint)
        spans = np.full(2 * count, np.inf)  # the interval after each point, then before
        spans[starts] = widths
        spans[count + starts + 1] = widths
        limits = self.limits[:, self.joint]
        cost = self._cost(np.concatenate([mismatch, -mismatch], axis=1), spans,
                          np.concatenate([right[1:4], left[1:4]], axis=1),
                          np.concatenate([self.budget, self.budget]),
                          np.concatenate([limits, limits], axis=1))
        use_left = cost[:count] <= cost[count:]
        use_left[self.slices[:-1]] = use_left[self.slices[1:] - 1] = False  # first, final rest
        # from the joint's end on it rests exactly (the correction goes before its end)
        use_left[self.last >= self.end_times[self.joint]] = False
        self.state = np.where(use_left, left[:3], right[:3])
        self.start_fix = np.where(use_left, mismatch, 0.0)[:, starts]  # at each interval start
        self.end_fix = np.where(use_left, 0.0, -mismatch)[:, starts + 1]  # ... and end
        budget = self.budget[starts]
        self.start_width = self._capped(self.start_fix, widths, budget)
        self.end_width = self._capped(self.end_fix, widths, budget)

    def _capped(self, mismatch: np.ndarray, widths: np.ndarray, budget: np.ndarray
                ) -> np.ndarray:
        """Widths (<= `widths`) over which corrections of `mismatch` keep the `budget`."""
        capped = widths.copy()
        peaks = END_PEAKS[self.degree][:, 0]
        with np.errstate(divide='ignore'):
            for m in (1, 2):
                size = np.abs(mismatch[m]) * peaks[m]
                capped = np.minimum(capped, (budget / (3.0 * size)) ** (1.0 / m))
        return capped

    def round_widths(self, resolution: float) -> np.ndarray:
        """Put the capped corrections' ends on the time grid; return them (s), new points."""
        starts, ends = self.times[self.starts], self.times[self.starts + 1]
        cap_start = self.start_width < self.widths
        cap_end = self.end_width < self.widths
        self.start_width = np.where(cap_start, np.maximum(
            resolution, np.round(self.start_width / resolution) * resolution), self.widths)
        self.end_width = np.where(cap_end, np.maximum(
            resolution, np.round(self.end_width / resolution) * resolution), self.widths)
        both = _end_error(np.concatenate([self.start_fix, self.end_fix], axis=1),
                          np.concatenate([self.start_width, self.end_width]), self.degree)
        fix = both[:, :len(self.starts)] + both[:, len(self.starts):]
        self.fix_bound = np.zeros((len(self.slices) - 1, 4))  # (joints, 4), then transposed
        np.maximum.at(self.fix_bound, self.interval_joint, fix.T)
        self.fix_bound = self.fix_bound.T
        # Between a point and the events merged into it (more than a resolution away) the
        # interpolation runs the piece of one side: both jerks within the limit, their
        # difference within twice it, and its integrals over the window.
        window = np.maximum.reduceat(np.maximum(self.times - self.first, self.last - self.times),
                                     self.slices[:-1])
        wide = window > resolution
        jerk = 2.0 * self.limits[2][wide]
        self.fix_bound[1:, wide] += jerk * np.array([window[wide] ** 2, window[wide],
                                                     np.ones(np.count_nonzero(wide))])
        return np.concatenate([(starts + self.start_width)[cap_start],
                               (ends - self.end_width)[cap_end]])

    def _cost(self, mismatch: np.ndarray, widths: np.ndarray, values: np.ndarray,
              budget: np.ndarray, limits: np.ndarray) -> np.ndarray:
        """How much of the room left in v, a, j (`limits`) a correction of `mismatch` takes."""
        error = _end_error(mismatch, self._capped(mismatch, widths, budget), self.degree)[1:]
        with np.errstate(invalid='ignore'):
            room = np.maximum(limits - np.abs(values), 0.0) + LIMIT_ERROR * limits
            # nan (an unbounded limit) -> 0, inf -> the largest float
            ratio = np.fmin(np.fmax(error / room, 0.0), _LARGEST)
        return np.max(ratio, axis=0)

    def spacing(self) -> np.ndarray:
        """Return the widest distance (s) between points inside each interval (error bound)."""
        joint = self.interval_joint
        tolerances = np.concatenate([POSITION_ERROR * self.range[joint][None],
                                     LIMIT_ERROR * self.limits[:, joint]])
        count = 3 if self.degree == CUBIC else 4  # (the cubic's jerk is not bounded)
        widths = np.full(len(self.peak), np.inf)
        power = self.degree + 1
        with np.errstate(divide='ignore', invalid='ignore'):
            for k in range(count):
                tolerance = tolerances[k]
                width = (tolerance / (PEANO[self.degree][k] * self.peak)) ** (1.0 / (power - k))
                widths = np.minimum(widths, np.where((0.0 < tolerance) & (tolerance < np.inf),
                                                     width, np.inf))
        return widths

    def gap_intervals(self) -> np.ndarray:
        """Return (joints, gaps): the interval of each joint each gap between events is in."""
        spans = self.bounds[self.starts + 1] - self.bounds[self.starts]
        return np.repeat(np.arange(len(self.starts)), spans).reshape(len(self.slices) - 1, -1)

    def evaluate(self, joints: np.ndarray, times: np.ndarray, interval: np.ndarray
                 ) -> np.ndarray:
        """Position, velocity, acceleration of `joints` (grouped) at `times` in `interval`."""
        values = self.derivatives(times, 3, times, joints=joints)
        count = len(self.starts)
        zero = np.zeros(count)
        starts, ends = self.times[self.starts], self.times[self.starts + 1]
        # the corrections from each interval's start and to its end, zero beyond their width
        start_fix, end_fix = self.start_fix, self.end_fix
        both = interpolant(self.degree, np.concatenate([-start_fix[0], end_fix[0]]),
                           np.concatenate([start_fix[1], zero]),
                           np.concatenate([start_fix[2], zero]),
                           np.concatenate([zero, end_fix[1]]),
                           np.concatenate([zero, end_fix[2]]),
                           np.concatenate([self.start_width, self.end_width]))
        from_start, to_end = both[:count], both[count:]
        from_start[:, 0] = start_fix[0]
        # where both span their interval, one polynomial from its start
        whole = (self.start_width == self.widths) & (self.end_width == self.widths)
        from_start[whole] += to_end[whole]
        ending = end_fix.any(axis=0)
        for coefficients, origins, widths, used in (
                (from_start, starts, self.start_width, start_fix.any(axis=0) | (whole & ending)),
                (to_end, ends - self.end_width, self.end_width, ending & ~whole)):
            if not used.any():
                continue
            local = times - origins[interval]
            within = used[interval] & (local >= 0.0) & (local <= widths[interval])
            values[:, within] += polynomial_derivatives(coefficients[interval[within]],
                                                        local[within], 3)
        return values

    def interpolation_bound(self, intervals: np.ndarray, segment: np.ndarray) -> np.ndarray:
        """Bound (4, joints) on the interpolation error over `segment` in `intervals`."""
        squared = segment * segment
        cubed = squared * segment
        powers = [squared * squared, cubed, squared, segment]  # h^(d + 1 - k), cubic: d = 3
        if self.degree == QUINTIC:
            powers = [cubed * cubed, squared * cubed] + powers[:2]
        bound = (PEANO[self.degree][:, None, None] * self.peak[intervals]
                 * np.stack(powers)[:, None, :])  # (4, joints, segments)
        if self.degree == CUBIC:
            bound[3] = np.inf
        return np.max(bound, axis=2, initial=0.0)


def _grid(schedules: Sequence[Sequence[ShapedMotion]], start: float, end: float,
          resolution: float):
    """Lay out the event points: (ticks, the joints with their intervals, clusters' last)."""
    # every joint's events (an instant of a joint may repeat: it joins its own cluster)
    own = [(j, events) for j, schedule in enumerate(schedules)
           for events in _schedule_events(schedule, start)]
    joined = np.concatenate([[start], *(events for _, events in own), [end]])
    owner = np.repeat([-1] + [j for j, _ in own] + [-1],
                      [1] + [len(events) for _, events in own] + [1])
    kept = joined <= end
    joined, owner = joined[kept], owner[kept]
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
    # every joint's entries: its own events' clusters, the message's first and last points
    mine = owner >= 0
    ends = np.arange(len(schedules)) * count
    keys, at = np.unique(np.concatenate([owner[mine] * count + cluster[mine], ends,
                                         ends + count - 1]), return_inverse=True)
    at = at.ravel()[:np.count_nonzero(mine)]
    joint, bounds = keys // count, keys % count
    first = np.full(len(keys), np.inf)
    last = np.full(len(keys), -np.inf)
    np.minimum.at(first, at, joined[mine])
    np.maximum.at(last, at, joined[mine])
    first = np.where(np.isfinite(first), first, points[bounds])
    last = np.where(np.isfinite(last), last, points[bounds])
    return ticks, _Joints(schedules, joint, bounds, first, last, points), joined[lasts]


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
    cubic = bool(np.all(np.isinf(joints.limits[2]))) and joints.acceleration_jumps()
    degree = CUBIC if cubic else QUINTIC
    joints.settle(degree)

    # Points inside the gaps between event points, where a piece needs them.
    gaps = np.diff(ticks) * resolution
    inside = joints.gap_intervals()  # (joints, gaps)
    widest = np.min(joints.spacing()[inside], axis=0, initial=np.inf)
    with np.errstate(divide='ignore', invalid='ignore'):
        pieces = np.ceil(gaps / widest)
    pieces = np.where(np.isfinite(pieces), pieces, 1.0)
    pieces = np.maximum(1, np.minimum(pieces, gaps // MIN_SPACING)).astype(np.int64)
    added = pieces - 1
    gap = np.repeat(np.arange(len(gaps)), added)  # the gap of each added point
    rank = np.arange(len(gap)) - np.repeat(np.cumsum(added) - added, added) + 1
    extra = ticks[gap] + np.rint(rank / pieces[gap] * (ticks[gap + 1] - ticks[gap])
                                 ).astype(np.int64)
    caps = joints.round_widths(resolution)
    extra = np.concatenate([extra, np.rint((caps - start) / resolution).astype(np.int64)])
    # never among the events of a cluster (the piece there is the one after its last event)
    cluster = np.searchsorted(ticks, extra, side='right') - 1
    extra = extra[start + extra * resolution > cluster_ends[cluster] + resolution]
    all_ticks = np.union1d(ticks, extra)
    times = start + all_ticks * resolution
    segment = np.diff(times)
    base = np.searchsorted(ticks, all_ticks, side='right') - 1  # event point at or before

    states = np.empty((3, len(times), len(schedules)))
    on_bound = np.zeros((len(schedules), len(times)), dtype=bool)
    at = np.searchsorted(all_ticks, ticks[joints.bounds])
    on_bound[joints.joint, at] = True
    states[:, at, joints.joint] = joints.state
    joint, point = np.nonzero(~on_bound)  # (grouped by joint)
    states[:, point, joint] = joints.evaluate(joint, times[point], inside[joint, base[point]])
    bound = (joints.interpolation_bound(inside[:, base[:-1]], segment) + joints.fix_bound)
    states[1:, -1, :] = 0.0  # at rest (exactly so in the motions; rounding aside)
    return ControllerPoints(offsets_ns=all_ticks, times=times, positions=states[0],
                            velocities=states[1],
                            accelerations=None if cubic else states[2], degree=degree,
                            error_bound=bound,
                            scale=np.concatenate([joints.range[None], joints.limits]))
