"""
The shaped motion: reference -> smoothing filter -> input shaper, evaluated exactly.

    q*(t) = sum_i A_i (h * q)(t - t_i)

q is a piecewise-polynomial reference (reference.py), h an optional smoothing kernel
(smoothing.py: box or truncated exponential), (A_i, t_i) an input shaper (shapers.py). All three
are linear and time-invariant, so a motion is replanned by replacing the FUTURE of the reference
only, from the reference's own state, while the filters keep running over its history: the output
stays continuous and every mode the chain cancels stays cancelled.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
import math
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from .limits import JointLimits
from .reference import DEGREE, PiecewiseReference, polynomial_reference, ruckig_reference, State
from .sampler import MotionSampler, SampleTable
from .shapers import identity, Shaper
from .smoothing import filtered_outputs, FilteredReference, MAX_ORDERS, SmoothingFilter

LIMIT_TOLERANCE = 1e-6
"""Relative tolerance on every limit check (velocity, acceleration, jerk, position)."""

_DENSE_SAMPLES = 256
_ONE_SIDED = 1e-9  # s, offset for one-sided limits at instants where a derivative jumps


@dataclass(frozen=True)
class ReferencePlanner:
    """Plans reference motions of one family: 'ruckig' (jerk may be inf), 'cubic', 'quintic'."""

    family: str
    max_velocity: float
    max_acceleration: float
    max_jerk: float

    def plan(self, state: State, goal: float, start_time: float) -> PiecewiseReference:
        """Plan the reference from `state` at `start_time` to rest at `goal`."""
        if self.family == 'ruckig':
            return ruckig_reference(state, goal, self.max_velocity, self.max_acceleration,
                                    self.max_jerk, start_time)
        degree = {'cubic': 3, 'quintic': 5}[self.family]
        limits = JointLimits(self.max_velocity, self.max_acceleration, self.max_jerk)
        return polynomial_reference(state, goal, limits, degree, start_time)

    def time_scaled(self, factor: float) -> 'ReferencePlanner':
        """Return the planner of references `factor` x as fast (limits x f, f^2, f^3)."""
        return replace(self, max_velocity=self.max_velocity * factor,
                       max_acceleration=self.max_acceleration * factor ** 2,
                       max_jerk=self.max_jerk * factor ** 3)

    def gentler(self, output_jerk: float) -> Iterator['ReferencePlanner']:
        """
        Yield fallback planners for a replan whose output would break the jerk limit.

        First a jerk-limited reference (a positive unit-area filter cannot raise the jerk of a
        reference above its own limit), then lower reference accelerations.
        """
        if self.family != 'ruckig':
            return
        jerk = min(self.max_jerk, output_jerk)
        if jerk < self.max_jerk:
            yield replace(self, max_jerk=jerk)
        for scale in (0.5, 0.25, 0.125, 1.0 / 16, 1.0 / 64):
            yield replace(self, max_acceleration=self.max_acceleration * scale, max_jerk=jerk)


@dataclass(frozen=True)
class ShapedMotion:
    """
    One joint's commanded motion, exact at any time from `valid_from` on.

    `limits` are the output's limits (checked on every replan); `planner` plans the reference.
    Before `start_time` the motion rests at `start_position`, after `end_time` at `goal`.
    """

    reference: PiecewiseReference
    planner: ReferencePlanner
    limits: JointLimits
    smoothing: Optional[SmoothingFilter] = None
    shaper: Shaper = field(default_factory=identity)
    start_time: float = 0.0
    valid_from: float = -math.inf

    @property
    def span(self) -> float:
        """How far back (s) the filter chain looks into the reference."""
        return (self.smoothing.length if self.smoothing else 0.0) + self.shaper.duration

    @property
    def end_time(self) -> float:
        """Instant (s) from which the motion rests at its goal."""
        return self.reference.end_time + self.span

    @property
    def duration(self) -> float:
        """end_time - start_time (s)."""
        return self.end_time - self.start_time

    @property
    def goal(self) -> float:
        """Return the final position."""
        return self.reference.final_position

    @property
    def start_position(self) -> float:
        """Position before the motion starts."""
        return self.reference.first_position

    @cached_property
    def _filtered(self) -> FilteredReference:
        """Prepare the smoothing filter's output over the reference (once per motion)."""
        return FilteredReference(self.smoothing, self.reference)

    @cached_property
    def sampler(self) -> MotionSampler:
        """Return the fast exact single-instant evaluator (built on first use, then kept)."""
        return MotionSampler.of(self)

    def state_at(self, time: float) -> Tuple[float, float, float, float]:
        """Return (position, velocity, acceleration, jerk) at one instant `time` (s), exact."""
        return self.sampler.state(time)

    def evaluate(self, times: ArrayLike, orders: int = 4) -> np.ndarray:
        """
        Position, velocity, acceleration and jerk at `times` (s): shape (4, n).

        `orders` (1..MAX_ORDERS) asks for derivatives 0..orders-1 instead: (orders, n).
        """
        return evaluate_motions([self], [times], orders)[0]

    def event_times(self) -> np.ndarray:
        """Instants (s) where a derivative of the output may jump, sorted."""
        delays = [0.0, self.smoothing.length] if self.smoothing else [0.0]
        shifts = self.shaper.times.tolist()  # (a few dozen sums: plain floats are quicker)
        return np.array(sorted({(start + delay) + shift for start in self.reference.breaks.tolist()
                                for delay in delays for shift in shifts}))

    def peaks(self, since: float = -math.inf) -> Tuple[float, float, float, Tuple[float, float]]:
        """
        Return peak |v|, |a|, |j| and the position range, from `since` to the end.

        Sampled at every event time (both one-sided limits) and on a dense uniform grid; the
        jerk is inf where the acceleration jumps.
        """
        first = max(since, self.start_time, self.valid_from)
        if first >= self.end_time:
            return 0.0, 0.0, 0.0, (self.goal, self.goal)
        events = self.event_times()
        events = events[(events >= first) & (events <= self.end_time)]
        grid = np.linspace(first, self.end_time, _DENSE_SAMPLES)
        # (at least a few ulps of the event time: far from t = 0, 1 ns is below the spacing)
        offsets = np.maximum(_ONE_SIDED, 4.0 * np.spacing(np.abs(events)))
        left, right = events - offsets, events + offsets
        inner = left >= first
        states = self.evaluate(np.concatenate([grid, left[inner], right]))
        jerk = float(np.max(np.abs(states[3])))
        # the one-sided accelerations were sampled above: left[inner], then right
        lefts = states[2, len(grid):len(grid) + int(inner.sum())]
        jumps = states[2, len(grid) + len(lefts):][inner] - lefts
        # A finite jerk moves the acceleration by at most 2 offsets x jerk across an event;
        # anything beyond that (and rounding) is a jump, however small the motion.
        # (A motion at rest has no acceleration to scale by: rounding is measured against the
        # acceleration limit there.)
        allowed = (1e-6 * float(np.max(np.abs(states[2]))) + 4 * offsets[inner] * jerk
                   + 1e-12 * self.limits.max_acceleration)
        if np.any(np.abs(jumps) > allowed):
            jerk = math.inf
        return (float(np.max(np.abs(states[1]))), float(np.max(np.abs(states[2]))), jerk,
                (float(np.min(states[0])), float(np.max(states[0]))))

    def smoothed_step_jerk_peak(self) -> float:
        """
        Return the exact peak |jerk| of a smoothed motion on a trapezoidal reference.

        The reference's acceleration must be piecewise constant (steps da_k at its breaks b_k).
        Then j(t) = sum_i A_i sum_k da_k h(t - t_i - b_k), h the smoothing kernel: between two
        event times it is C e^{-s t}, monotone, so its peak is a limit at an interval end.
        Raises ValueError for any other motion.
        """
        rows = self.reference.coefficients.tolist()
        if self.smoothing is None or any(row[3] or row[4] or row[5] for row in rows):
            raise ValueError('the step jerk peak needs a smoothing filter and a reference of '
                             'piecewise constant acceleration')
        return step_jerk_peak(self.reference.breaks.tolist(), [2.0 * row[2] for row in rows],
                              self.smoothing, self.shaper)

    def limit_violations(self, since: float = -math.inf) -> Tuple[str, ...]:
        """Names of the limits the output breaks from `since` on (empty if none)."""
        velocity, acceleration, jerk, (low, high) = self.peaks(since)
        limits = self.limits
        scale = 1.0 + LIMIT_TOLERANCE
        broken = []
        if velocity > limits.max_velocity * scale:
            broken.append(f'velocity {velocity:.6g} > {limits.max_velocity:.6g}')
        if acceleration > limits.max_acceleration * scale:
            broken.append(f'acceleration {acceleration:.6g} > {limits.max_acceleration:.6g}')
        if jerk > limits.max_jerk * scale:
            broken.append(f'jerk {jerk:.6g} > {limits.max_jerk:.6g}')
        margin = LIMIT_TOLERANCE * max(1.0, abs(low), abs(high))
        if limits.min_position is not None and low < limits.min_position - margin:
            broken.append(f'position {low:.6g} < {limits.min_position:.6g}')
        if limits.max_position is not None and high > limits.max_position + margin:
            broken.append(f'position {high:.6g} > {limits.max_position:.6g}')
        return tuple(broken)

    def delayed(self, delay: float) -> 'ShapedMotion':
        """Return the same motion started `delay` s later (only valid from rest)."""
        reference = replace(self.reference, breaks=self.reference.breaks + delay)
        motion = replace(self, reference=reference, start_time=self.start_time + delay,
                         valid_from=self.valid_from + delay)
        if 'sampler' in self.__dict__:  # already built: shift it rather than rebuild it
            motion.__dict__['sampler'] = self.sampler.delayed(motion, delay)
        return motion

    def stretched(self, end_time: float) -> 'ShapedMotion':
        """
        Return this motion from rest slowed down to end at `end_time` (s), not before.

        The reference is time-scaled about its start (its velocity, acceleration and jerk
        scale by f, f^2, f^3 with f <= 1) and the filter chain is kept: the output still
        holds every limit and cancels the same modes. The reference planner is scaled alike,
        so a later replan keeps the slower pace. Raises ValueError for a replanned motion or
        an `end_time` before the motion's end.
        """
        if self.valid_from > self.start_time:
            raise ValueError('only a motion planned from rest can be stretched')
        if not end_time >= self.end_time - 4.0 * float(np.spacing(abs(self.end_time))):
            raise ValueError(f'cannot end at {end_time!r}: the motion ends at {self.end_time!r}')
        duration = self.reference.end_time - self.reference.start_time
        target = end_time - self.span - self.reference.start_time
        if end_time <= self.end_time or target <= duration:
            return self
        factor = duration / target
        return replace(self, reference=self.reference.time_scaled(factor),
                       planner=self.planner.time_scaled(factor))

    def replanned(self, time: float, goal: float) -> 'ShapedMotion':
        """
        Return the same filter chain with a new goal from `time` (s) on; continuous output.

        The reference's future is replanned from the reference's own state at `time`. If the
        output would break a limit (a reversal swings the reference acceleration inside the
        filter window), gentler references are tried; if none fits now, the change is made at
        the first of a sequence of later instants (spaced ever wider) where one does, at the
        latest once the motion has ended. Raises ValueError for a goal outside the position
        bounds, RuntimeError if no instant up to the end fits.
        """
        goal = float(goal)
        self.limits.check_position(goal)
        step = max(self.span, 1e-3) / 8.0
        since = max(time, self.valid_from)
        history = self.reference.dropped_before(since - self.span)
        planners = [self.planner, *self.planner.gentler(self.limits.max_jerk)]
        instant = since
        while True:
            candidate = self._try_replan(instant, goal, since, history, planners)
            if candidate is not None:
                return candidate
            if instant > self.end_time:
                raise RuntimeError(f'no replan to {goal} holds the limits')
            instant += step
            step *= 1.5  # later tries further apart: an infeasible state can last a while

    def _try_replan(self, time: float, goal: float, since: float,
                    history: PiecewiseReference, planners: Sequence[ReferencePlanner]
                    ) -> Optional['ShapedMotion']:
        """Replan `history` at `time` (the first of `planners` that fits); valid from `since`."""
        state = self.reference.state(time)
        for planner in planners:
            try:
                reference = history.followed_by(planner.plan(state, goal, time))
            except RuntimeError:
                continue
            candidate = replace(self, reference=reference, valid_from=since)
            if not candidate.limit_violations(since):
                return candidate
        return None


def evaluate_schedule(schedule: Sequence[ShapedMotion], times: ArrayLike,
                      orders: int = 4) -> np.ndarray:
    """
    Evaluate a joint's schedule exactly (ShapedMotion.evaluate): (orders, n).

    A schedule lists a joint's motions, each in effect from its valid_from on (the first one
    before that of the second).
    """
    times = np.asarray(times, dtype=float)
    if len(schedule) == 1:
        return schedule[0].evaluate(times, orders)
    which = np.searchsorted([motion.valid_from for motion in schedule[1:]], times,
                            side='right')
    values = np.empty((orders, len(times)))
    for index in np.unique(which):
        chosen = which == index
        values[:, chosen] = schedule[index].evaluate(times[chosen], orders)
    return values


def evaluate_motions(motions: Sequence[ShapedMotion], times: Sequence[ArrayLike],
                     orders: int = 4) -> List[np.ndarray]:
    """
    Return ShapedMotion.evaluate of each motion at its `times`: [(orders, n_k)].

    The smoothing filters of all the motions are evaluated (and set up, on first use) in one
    vectorised pass, smoothing.filtered_outputs: what planning the joints of one goal needs.
    """
    if not 1 <= orders <= MAX_ORDERS:
        raise ValueError(f'orders must be 1..{MAX_ORDERS}, got {orders}')
    times = [np.atleast_1d(np.asarray(instants, dtype=float)) for instants in times]
    shifted = [(instants[:, None] - motion.shaper.times[None, :]).ravel()
               for motion, instants in zip(motions, times)]
    smoothed = [k for k, motion in enumerate(motions) if motion.smoothing is not None]
    bases = dict(zip(smoothed, filtered_outputs([motions[k]._filtered for k in smoothed],
                                                [shifted[k] for k in smoothed], orders)))
    results = []
    for k, (motion, instants) in enumerate(zip(motions, times)):
        base = bases.get(k)
        if base is None:  # no smoothing: the reference itself, of degree DEGREE
            base = np.zeros((orders, len(shifted[k])))
            base[:DEGREE + 1] = motion.reference.derivatives(shifted[k],
                                                             min(orders, DEGREE + 1))
        values = base.reshape(orders, len(instants), -1) @ motion.shaper.amplitudes
        # At rest exactly at the goal from the end on (the filters reach it up to rounding).
        after = instants >= motion.end_time
        values[0] = np.where(after, motion.goal, values[0])
        values[1:] = np.where(after, 0.0, values[1:])
        results.append(values)
    return results


def sample_tables(motions: Sequence[ShapedMotion]) -> List[SampleTable]:
    """
    Return each motion's SampleTable (MotionSampler.table), computed together.

    The Taylor data every sampler lacks come from one evaluate_motions call (an image's from
    its lead's): a table per joint of a goal costs a fraction of one computed alone.
    """
    work: Dict[int, Tuple[ShapedMotion, List[int], List[float]]] = {}
    for motion in motions:
        source, indices, centers = motion.sampler.missing()
        if indices:
            work[id(source)] = source, indices, centers
    jobs = list(work.values())
    for (source, indices, _), values in zip(jobs, evaluate_motions(
            [job[0] for job in jobs], [job[2] for job in jobs], MAX_ORDERS)):
        source.sampler.store(indices, values)
    return [motion.sampler.table() for motion in motions]


def synchronized(motions: Sequence[ShapedMotion]) -> List[ShapedMotion]:
    """Stretch motions planned from rest to end together, with the slowest (see stretched)."""
    end = max(motion.end_time for motion in motions)
    return [motion.stretched(end) for motion in motions]


def step_jerk_peak(breaks: Sequence[float], accelerations: Sequence[float],
                   smoothing: SmoothingFilter, shaper: Shaper) -> float:
    """
    Return the exact peak |jerk| of a piecewise-constant acceleration, smoothed and shaped.

    `accelerations[k]` holds on [breaks[k], breaks[k + 1]] (zero outside). With steps da_k at
    b_k, the jerk is j(t) = c sum_i A_i sum_k da_k e^{-s (t - t_i - b_k)} over the kernels
    active at t (t_i + b_k <= t < t_i + b_k + T; c, s, T the kernel's height, decay and
    length): between consecutive kernel starts and ends it is C e^{-s t}, whose magnitude
    only decays (s >= 0), so its peak is the value just after one of them. One sweep over
    those events (sorted), the sum decaying between them, gives every such value:
    O(events log events), plain floats.
    """
    fade = math.exp(-smoothing.decay * smoothing.length)
    length = smoothing.length
    impulses = list(zip(shaper.times.tolist(), shaper.amplitudes.tolist()))
    events = []  # (instant, change of the sum there)
    previous = 0.0
    for index, start in enumerate(breaks):
        acceleration = accelerations[index] if index < len(accelerations) else 0.0
        step, previous = acceleration - previous, acceleration
        if step:
            for delay, amplitude in impulses:
                events.append((start + delay, amplitude * step))
                events.append((start + length + delay, -amplitude * step * fade))
    events.sort()
    decay = smoothing.decay
    total = peak = 0.0
    now = events[0][0] if events else 0.0
    for instant, change in events:
        if instant != now:  # the value just after the events at `now`, then its decay
            peak = max(peak, abs(total))
            if decay:
                total *= math.exp(-decay * (instant - now))
            now = instant
        total += change
    return smoothing.height * max(peak, abs(total))
