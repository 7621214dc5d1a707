"""
Exact single-instant evaluation of a shaped motion, for streaming setpoints.

Between two consecutive event times of a ShapedMotion (where a derivative may jump) the output
of the chain is analytic: P(tau) + C e^{-s tau}, s the smoothing decay, P of degree <= 5
(reference.DEGREE; 6 when s = 0: the box integrates the reference once). Expanded about a
point c of the interval (tau = t - c, n! the factorial):

    y(t) = sum_{n <= 5} y^(n)(c) tau^n / n!  +  y^(6)(c) tau^6 phi_6(-s tau),
    phi_k(x) = sum_{i >= 0} x^i / (i + k)!,         phi_k(x) = 1 / k! + x phi_{k+1}(x),

exactly, in both cases (phi_6(0) = 1/6!). The k-th derivative of tau^6 phi_6(-s tau) is
tau^(6-k) phi_(6-k)(-s tau). Intervals are cut so that |s tau| <= 1 about their midpoint, where
the series truncated after PHI_TERMS terms is exact to rounding; the Taylor data y^(n)(c) come
from the chain's own exact evaluator (ShapedMotion.evaluate), once per interval, on its first
sample. A sample then costs a bisection and a few dozen floating-point operations in plain
Python (no numpy call), which is what a node streaming at 1 kHz needs. A SampleTable holds
the data of every interval as plain floats: it is computed where the motion is planned and
sampled where it is streamed (the trajectory_generator's two processes). For many instants at
once, Pieces holds the same intervals (and the rests before and after the motion) as arrays:
MotionSampler.derivatives runs state's arithmetic on them with numpy, and the controller points
of a joint's schedule (controller_points.py) join the pieces of its motions.
"""
from __future__ import annotations

from bisect import bisect_left, bisect_right
import math
from typing import List, Optional, Protocol, Sequence, Tuple
import weakref

import numpy as np
from numpy.typing import ArrayLike

from .smoothing import MAX_ORDERS, SmoothingFilter

PHI_TERMS = 16
"""Terms of the phi_6 series: the first omitted one is below 2e-20 for |x| <= 1."""

_PHI_WEIGHTS = tuple(1.0 / math.factorial(i + 6) for i in reversed(range(PHI_TERMS)))
_MAX_DECAY_SPAN = 2.0  # s x interval width: |s tau| <= 1 about the midpoint

Sample = Tuple[float, float, float, float]
"""(position, velocity, acceleration, jerk)."""

Row = Tuple[float, float, float, float, float, float, float]
"""Taylor data about an interval's centre c: y(c), y'(c), y''(c)/2!, ..., y^(5)(c)/5!, y^(6)(c)."""

_SCALE = np.array([1.0 / math.factorial(n) for n in range(MAX_ORDERS - 1)] + [1.0])


class SampledMotion(Protocol):
    """What the sampler needs of a motion (ShapedMotion has it; no import of it here)."""

    smoothing: Optional[SmoothingFilter]
    end_time: float
    start_position: float
    goal: float

    def evaluate(self, times: ArrayLike, orders: int = 4) -> np.ndarray:
        """Return derivatives 0..orders-1 at `times`, exact: shape (orders, n)."""

    def event_times(self) -> np.ndarray:
        """Return the instants where a derivative may jump, sorted."""

    @property
    def sampler(self) -> 'MotionSampler':
        """Return the sampler the motion keeps."""


def phi_3_to_6(x: float) -> Tuple[float, float, float, float]:
    """Return phi_3(x) .. phi_6(x) for |x| <= 1 (series + the exact recurrence)."""
    phi6 = 0.0
    for weight in _PHI_WEIGHTS:
        phi6 = phi6 * x + weight
    phi5 = 1.0 / 120.0 + x * phi6
    phi4 = 1.0 / 24.0 + x * phi5
    return 1.0 / 6.0 + x * phi4, phi4, phi5, phi6


def taylor_derivatives(rows: np.ndarray, tau: np.ndarray, decays: ArrayLike,
                       orders: int) -> np.ndarray:
    """
    Return derivatives 0..orders-1 (orders <= MAX_ORDERS) of Taylor data at `tau`: (orders, n).

    `rows` (n, 7) are Row data about expansion points, `tau` (n,) the times from them (s),
    `decays` the smoothing decay s (1/s) of each (or one for all): exact for |s tau| <= 1.
    Derivatives 0..3 are SampleTable.state's arithmetic on arrays (equal to it bitwise).
    """
    a0, a1, a2, a3, a4, a5, b = rows.T
    decays = np.asarray(decays, dtype=float)
    if decays.any():
        x = -decays * tau
        phi3, phi4, phi5, phi6 = phi_3_to_6(x)
        phi2 = 0.5 + x * phi3  # phi_k(x) = 1 / k! + x phi_(k+1)(x); phi_0 = e^x
        phi1 = 1.0 + x * phi2
        phi0 = 1.0 + x * phi1
    else:
        phi0, phi1, phi2, phi3, phi4, phi5, phi6 = (1.0 / math.factorial(k) for k in range(7))
    t2 = tau * tau
    t3 = t2 * tau
    # the polynomial part (its 6th derivative is 0), then b tau^6 phi_6(-s tau) and the
    # derivatives of the latter, tau^(6-k) phi_(6-k)(-s tau)
    values = np.empty((orders, len(tau)))
    values[0] = (a0 + tau * (a1 + tau * (a2 + tau * (a3 + tau * (a4 + tau * a5))))
                 + b * t3 * t3 * phi6)
    if orders > 1:
        values[1] = (a1 + tau * (2.0 * a2 + tau * (3.0 * a3 + tau * (4.0 * a4 + tau * 5.0 * a5)))
                     + b * t2 * t3 * phi5)
    if orders > 2:
        values[2] = (2.0 * a2 + tau * (6.0 * a3 + tau * (12.0 * a4 + tau * 20.0 * a5))
                     + b * t2 * t2 * phi4)
    if orders > 3:
        values[3] = 6.0 * a3 + tau * (24.0 * a4 + tau * 60.0 * a5) + b * t3 * phi3
    if orders > 4:
        values[4] = 24.0 * a4 + tau * 120.0 * a5 + b * t2 * phi2
    if orders > 5:
        values[5] = 120.0 * a5 + b * tau * phi1
    if orders > 6:
        values[6] = b * phi0
    return values


class Pieces:
    """
    A function of time (a motion, a schedule of motions) as analytic pieces, in arrays.

    Piece p holds from `breaks[p]` on (`breaks` (P,) non-decreasing, the first -inf): Taylor
    data `rows` (P, 7) about `centers` (P,) with decay `decays` (P,), or, where `rest` (P,) is
    set, the constant rows[p, 0] (a motion's rest before its first interval and from its end
    on). Right-continuous: a break belongs to the piece from it on, or with `left` to the one
    before it.
    """

    __slots__ = ('breaks', 'rows', 'centers', 'decays', 'rest')

    def __init__(self, breaks: np.ndarray, rows: np.ndarray, centers: np.ndarray,
                 decays: np.ndarray, rest: np.ndarray) -> None:
        self.breaks, self.rows, self.centers = breaks, rows, centers
        self.decays, self.rest = decays, rest

    def delayed(self, delay: float, end_time: float) -> 'Pieces':
        """Return a motion's pieces (`self`) started `delay` s later, ending at `end_time`."""
        breaks = self.breaks + delay
        breaks[-1] = end_time  # (the delayed motion's own, to its rounding)
        return Pieces(breaks, self.rows, self.centers + delay, self.decays, self.rest)

    @classmethod
    def joined(cls, parts: Sequence['Pieces']) -> 'Pieces':
        """Return the pieces of `parts` one after the other (their breaks as they are)."""
        return cls(*(np.concatenate([getattr(part, name) for part in parts])
                     for name in cls.__slots__))

    def part(self, low: float, high: float) -> 'Pieces':
        """Return the pieces in effect from `low` (its first break) until `high` (s)."""
        first = int(np.searchsorted(self.breaks, low, side='right')) - 1
        end = int(np.searchsorted(self.breaks, high, side='left'))
        breaks = self.breaks[first:end].copy()
        breaks[:1] = low
        return Pieces(breaks, self.rows[first:end], self.centers[first:end],
                      self.decays[first:end], self.rest[first:end])

    def locate(self, anchors: np.ndarray, left: bool = False) -> np.ndarray:
        """Return the piece of each anchor (s): the one from it on, or with `left` up to it."""
        return np.searchsorted(self.breaks, anchors, side='left' if left else 'right') - 1

    def evaluate(self, index: np.ndarray, times: np.ndarray, orders: int) -> np.ndarray:
        """Return derivatives 0..orders-1 of pieces `index` at `times` (s): (orders, n)."""
        tau = np.where(self.rest[index], 0.0, times - self.centers[index])
        return taylor_derivatives(self.rows[index], tau, self.decays[index], orders)

    def derivatives(self, times: ArrayLike, orders: int = 4, left: bool = False,
                    anchors: Optional[ArrayLike] = None) -> np.ndarray:
        """
        Return derivatives 0..orders-1 (orders <= MAX_ORDERS) at `times`: (orders, n).

        Each time on the piece of its anchor (by default the time itself), see `locate`.
        """
        if not 1 <= orders <= MAX_ORDERS:
            raise ValueError(f'orders must be 1..{MAX_ORDERS}, got {orders}')
        times = np.atleast_1d(np.asarray(times, dtype=float))
        anchors = times if anchors is None else np.atleast_1d(np.asarray(anchors, dtype=float))
        return self.evaluate(self.locate(anchors, left), times, orders)


class SampleTable:
    """
    Position, velocity, acceleration and jerk of a motion at one instant, from plain floats.

    The intervals of the motion (starts, expansion points) and the Taylor data about each
    expansion point: a sample is a bisection and a few dozen floating-point operations in
    plain Python, no numpy call. A table holds no reference to its motion and pickles as
    lists of floats, so it can be computed in one process and sampled in another
    (MotionSampler.table). Right-continuous at event times; it rests at `start_sample` before
    the first interval and at `end_sample` from `end_time` on.
    """

    __slots__ = ('_starts', '_centers', '_rows', 'decay', 'end_time', 'start_sample',
                 'end_sample')

    def __init__(self, starts: List[float], centers: List[float], rows: List[Optional[Row]],
                 decay: float, end_time: float, start_sample: Sample,
                 end_sample: Sample) -> None:
        self._starts = starts  # interval starts (s), increasing
        self._centers = centers  # expansion point of each interval (s)
        self._rows = rows  # Taylor data about each centre (None: not computed yet)
        self.decay = decay  # the smoothing decay s (1/s), 0 without one
        self.end_time = end_time
        self.start_sample = start_sample
        self.end_sample = end_sample

    def __len__(self) -> int:
        """Return the number of intervals."""
        return len(self._starts)

    def intervals(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the starts and ends (s) of the intervals: one analytic piece on each."""
        starts = np.array(self._starts, dtype=float)
        return starts, np.append(starts[1:], self.end_time)

    def shifted(self, delay: float) -> 'SampleTable':
        """Return the table of the same motion started `delay` s later (rows shared)."""
        return SampleTable([start + delay for start in self._starts],
                           [center + delay for center in self._centers], self._rows,
                           self.decay, self.end_time + delay, self.start_sample,
                           self.end_sample)

    def _row(self, index: int) -> Row:
        """Return the Taylor data of interval `index` (a table has all of them)."""
        raise RuntimeError(f'interval {index} of this table has no Taylor data')

    def state(self, time: float) -> Sample:
        """Return (position, velocity, acceleration, jerk) at `time` (s)."""
        if time >= self.end_time:
            return self.end_sample
        index = bisect_right(self._starts, time) - 1
        if index < 0:
            return self.start_sample
        a0, a1, a2, a3, a4, a5, b = self._rows[index] or self._row(index)
        tau = time - self._centers[index]
        if self.decay:
            phi3, phi4, phi5, phi6 = phi_3_to_6(-self.decay * tau)
        else:
            phi3, phi4, phi5, phi6 = 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0, 1.0 / 720.0
        t2 = tau * tau
        t3 = t2 * tau
        position = (a0 + tau * (a1 + tau * (a2 + tau * (a3 + tau * (a4 + tau * a5))))
                    + b * t3 * t3 * phi6)
        velocity = (a1 + tau * (2.0 * a2 + tau * (3.0 * a3 + tau * (4.0 * a4 + tau * 5.0 * a5)))
                    + b * t2 * t3 * phi5)
        acceleration = (2.0 * a2 + tau * (6.0 * a3 + tau * (12.0 * a4 + tau * 20.0 * a5))
                        + b * t2 * t2 * phi4)
        jerk = 6.0 * a3 + tau * (24.0 * a4 + tau * 60.0 * a5) + b * t3 * phi3
        return position, velocity, acceleration, jerk


class MotionSampler(SampleTable):
    """
    The SampleTable of one motion, its Taylor data computed on demand, exact.

    `MotionSampler.of(motion)` lays out the intervals (tens of microseconds); the Taylor data
    of an interval are computed on its first sample (one exact evaluation, tens of
    microseconds) and kept, so planning stays cheap and a sample takes a few microseconds;
    `table()` computes all of them at once, and so do `pieces()` and `derivatives` (vectorised,
    on Pieces). It agrees with ShapedMotion.evaluate to rounding.
    """

    __slots__ = ('_motion', '_source', 'events', '_pieces')

    def __init__(self, motion: SampledMotion, starts: List[float], centers: List[float],
                 events: np.ndarray, rows: Optional[List[Optional[Row]]] = None,
                 source: Optional[Tuple[SampledMotion, float, float]] = None) -> None:
        super().__init__(starts, centers, rows if rows is not None else [None] * len(centers),
                         float(motion.smoothing.decay) if motion.smoothing else 0.0,
                         float(motion.end_time), (float(motion.start_position), 0.0, 0.0, 0.0),
                         (float(motion.goal), 0.0, 0.0, 0.0))
        # A weak reference: the motion keeps its sampler (ShapedMotion.sampler), and a strong
        # one back would make every motion a reference cycle, freed only by the cyclic GC.
        # The rows are shared with delayed copies (a shift leaves them alone).
        self._motion = weakref.ref(motion)
        # (lead, ratio, offset): this motion is offset + ratio x lead (image), whose sampler
        # has the same intervals; held strongly (the lead refers to nothing of this motion)
        self._source = source
        # the event times (s) the intervals were laid out from (moved with them by a delay)
        self.events = events
        self._pieces: Optional[Pieces] = None  # (computed once, moved by a delay)

    @classmethod
    def of(cls, motion: SampledMotion) -> 'MotionSampler':
        """Lay out `motion`'s intervals: its event times, cut so that |s tau| <= 1."""
        decay = float(motion.smoothing.decay) if motion.smoothing else 0.0
        times = np.asarray(motion.event_times(), dtype=float)
        events = times.tolist()
        starts: List[float] = []
        # (plain floats: a dozen intervals, where numpy calls would cost ten times more)
        for left, right in zip(events, events[1:]):
            width = right - left
            cuts = max(1, math.ceil(decay * width / _MAX_DECAY_SPAN))  # equal parts
            starts += [left + width * part / cuts for part in range(cuts)]
        ends = starts[1:] + events[-1:]
        return cls(motion, starts, [0.5 * (start + end) for start, end in zip(starts, ends)],
                   times)

    def delayed(self, motion: SampledMotion, delay: float) -> 'MotionSampler':
        """Return the sampler of `motion`, this sampler's motion started `delay` s later."""
        sampler = MotionSampler(motion, [start + delay for start in self._starts],
                                [center + delay for center in self._centers],
                                self.events + delay, self._rows)
        if self._pieces is not None and self._pieces.breaks[-2] + delay < sampler.end_time:
            sampler._pieces = self._pieces.delayed(delay, sampler.end_time)
        return sampler

    def image(self, motion: SampledMotion, lead: SampledMotion, ratio: float,
              offset: float) -> 'MotionSampler':
        """
        Return the sampler of `motion` = offset + ratio x `lead`, this sampler's motion.

        The two motions share their event times and filter chain (an affine image of the
        reference under the same chain): the image's Taylor data are the lead's, mapped (the
        lead's computed once, for both), instead of an evaluation of its own.
        """
        return MotionSampler(motion, list(self._starts), list(self._centers), self.events,
                             source=(lead, float(ratio), float(offset)))

    def missing(self) -> Tuple[SampledMotion, List[int], List[float]]:
        """
        Return what gives the Taylor data this sampler lacks: (motion, intervals, times).

        The motion to evaluate (an image's lead), the intervals of its sampler without Taylor
        data and their expansion points (s); `store` takes the evaluation there
        (shaped_motion.sample_tables evaluates those of many samplers at once).
        """
        if self._source is not None:
            return self._source[0].sampler.missing()
        motion = self._motion()
        if motion is None:
            raise RuntimeError('the motion of this sampler no longer exists')
        indices = [index for index, row in enumerate(self._rows) if row is None]
        return motion, indices, [self._centers[index] for index in indices]

    def store(self, indices: List[int], values: np.ndarray) -> None:
        """Keep the Taylor data of intervals `indices`: derivatives 0..6 at their centres."""
        for index, row in zip(indices, (values.T * _SCALE).tolist()):
            self._rows[index] = tuple(row)

    def _taylor(self, indices: List[int]) -> None:
        """Compute and keep the Taylor data of the intervals `indices` (one evaluation)."""
        if self._source is not None:
            lead, ratio, offset = self._source
            rows = lead.sampler._rows
            missing = [index for index in indices if rows[index] is None]
            if missing:
                lead.sampler._taylor(missing)
            for index in indices:
                row = [ratio * value for value in rows[index]]
                row[0] += offset
                self._rows[index] = tuple(row)
            return
        motion = self._motion()
        if motion is None:
            raise RuntimeError('the motion of this sampler no longer exists')
        self.store(indices, motion.evaluate([self._centers[i] for i in indices], MAX_ORDERS))

    def _row(self, index: int) -> Row:
        """Compute and keep the Taylor data of interval `index`."""
        self._taylor([index])
        return self._rows[index]

    def pieces(self) -> 'Pieces':
        """Return the motion as Pieces (every interval's Taylor data computed, then kept)."""
        if self._pieces is None:
            missing = [index for index, row in enumerate(self._rows) if row is None]
            if missing:
                self._taylor(missing)
            kept = bisect_left(self._starts, self.end_time)  # (intervals before the end)
            rests = [(self.start_sample[0],) + (0.0,) * 6, (self.end_sample[0],) + (0.0,) * 6]
            rest = np.zeros(kept + 2, dtype=bool)
            rest[[0, -1]] = True
            self._pieces = Pieces(np.array([-math.inf] + self._starts[:kept] + [self.end_time]),
                                  np.array(rests[:1] + self._rows[:kept] + rests[1:]),
                                  np.array([0.0] + self._centers[:kept] + [0.0]),
                                  np.full(kept + 2, self.decay), rest)
        return self._pieces

    def derivatives(self, times: ArrayLike, orders: int = 4, left: bool = False,
                    anchors: Optional[ArrayLike] = None) -> np.ndarray:
        """
        Return derivatives 0..orders-1 (orders <= MAX_ORDERS) at `times`: (orders, n).

        Vectorised and exact like `state`. Each time is evaluated on the analytic piece of
        the interval that holds its anchor (by default the time itself): the interval from
        the anchor on (right-continuous, as `state`), or with `left` the one up to it, which
        gives the limit from the left at an event; a piece evaluated a little outside its
        interval is its analytic continuation. Anchors before the first interval or from
        `end_time` on (after it, with `left`) give the rest there (Pieces).
        """
        return self.pieces().derivatives(times, orders, left, anchors)

    def table(self) -> SampleTable:
        """Return a SampleTable with the Taylor data of every interval (computed at once)."""
        missing = [index for index, row in enumerate(self._rows) if row is None]
        if missing:
            self._taylor(missing)
        return SampleTable(list(self._starts), list(self._centers), list(self._rows),
                           self.decay, self.end_time, self.start_sample, self.end_sample)
