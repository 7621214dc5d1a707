"""
Planning for modes that change with the pose: methods tuned to where each phase happens.

A method on a scheduled joint is 'PROFILE[+SHAPER][@WHERE]':

| WHERE    | what is tuned, and to which frequency                                              |
|----------|------------------------------------------------------------------------------------|
| (none)   | MotionPlanner's method on the modes as given (the schedule's factor is ignored)     |
| `start`, `mid`, `end` | the method tuned to the modes at the start, halfway, or the goal       |
| `range`  | one filter for the whole move: EI-family shapers sized for the frequency range the  |
|          | move sweeps (robust Vtol over it), other shapers and the smoothing at its centre   |
| `phases` | one filter per phase of the reference (acceleration, deceleration), tuned to the    |
|          | range where that phase's output happens; `jerk_limited@phases` is the dissociated  |
|          | jerk-limited profile (Béarée and Olabi, RCIM 29(2), 2013): each phase's jerk time  |
|          | one damped period at that phase's frequency; `damped_jerk@phases` the dissociated  |
|          | damped-jerk profile: each phase's jerk a decaying staircase (damped_jerk_steps) at |
|          | that phase's frequency and damping                                                 |
| `edges`  | one filter per acceleration change of the reference, tuned to where its output      |
|          | happens (phase_shaping.py aligns the edges of a phase on one mean delay)           |

`phases` and `edges` take the profiles ruckig, trapezoid and jerk_limited (whose box is a ramp
per edge), `phases` also damped_jerk; their motions end exactly at rest at the goal and hold
every limit (the reference's limits are lowered until the output fits). The filters never
change during a move: each edge's output is a convex combination of delayed copies of that
edge (no continuously varying delay, which would add velocity and acceleration beyond the
reference's).

The scheduling position is the joint's own (the motion's position), or `scheduling`, a function
of absolute times giving another joint's positions.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
import math
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import nnls

from .auto import DEFAULT_VTOL, EI_SHAPERS, robust_vtol
from .limits import JointLimits, Mode
from .methods import MotionPlanner, parse_method
from .phase_shaping import aligned, Edge, EdgeFilter, phases, reference_edges, \
    shaped_reference
from .reference import PiecewiseReference
from .schedule import FrequencySchedule
from .scheduled_axis import cubic_inputs, ScheduledAxis
from .shaped_motion import ReferencePlanner, ShapedMotion
from .shapers import identity, Shaper, shaper_for_modes

PLACEMENTS = ('start', 'mid', 'end', 'range', 'phases', 'edges')
"""Where a scheduled method is tuned (module docstring)."""

PIECEWISE = ('phases', 'edges')
"""Placements with one filter per phase or edge of the reference."""

PIECEWISE_PROFILES = ('ruckig', 'trapezoid', 'jerk_limited', 'damped_jerk')
"""Profiles the piecewise placements take (damped_jerk: @phases only)."""

DAMPED_JERK_STEPS = 8
"""Steps of the damped-jerk staircase per window (more when the window holds 8 periods)."""

Scheduling = Callable[[np.ndarray], np.ndarray]
"""Another joint's rows position, velocity, acceleration (3, n) at absolute times (s)."""


@dataclass(frozen=True)
class FollowedMotion:
    """
    A Scheduling read from another joint's motion (it pickles, unlike a closure).

    Rows position, velocity, acceleration (3, n) of `motion` at absolute times (s): at rest
    at its goal after its end, at its start before it begins.
    """

    motion: ShapedMotion

    def __call__(self, times: np.ndarray) -> np.ndarray:
        """Return the rows (3, n) at `times` (s)."""
        return self.motion.evaluate(np.atleast_1d(np.asarray(times, dtype=float)), 3)


_SAMPLES = 9                # positions sampled over a span to find its frequency range
_TUNINGS = 2                # filter tunings, each followed by a correction of the goal
_GOAL_ITERATIONS = 8        # corrections of the reference's goal with the filters fixed
_GOAL_TOLERANCE = 1e-13     # relative to the distance: then the last position is pinned
_LOWERINGS = 16             # reference limit reductions (x 0.8) before giving up
_PLANT_PASSES = 3           # amplitude solves on the plant per reference (then aligned again)
_HEAVY = 1e3               # weight of each edge's amplitude sum in the NNLS fit
_PULL = 1e-3               # weight pulling the amplitudes towards the tuned shaper's
_PLANT_STEP = 1e-3          # s, grid of the plant's end weights (at most)
_PLANT_SAMPLES = 64         # grid steps per shortest damped period
_WIDTH_STEP = 0.005         # swept half-widths are rounded up to this (robust designs cached)


def parse_scheduled_method(text: str) -> Tuple[str, str, Optional[str]]:
    """'ruckig+zvd@edges' -> ('ruckig', 'zvd', 'edges'); no '@' gives None. ValueError."""
    base, at, where = str(text).strip().partition('@')
    profile, shaper = parse_method(base)
    if not at:
        return profile, shaper, None
    if where not in PLACEMENTS:
        raise ValueError(f'unknown placement {where!r}; choose one of {", ".join(PLACEMENTS)}')
    if where in PIECEWISE and profile not in PIECEWISE_PROFILES:
        raise ValueError(f'@{where} takes the profiles {", ".join(PIECEWISE_PROFILES)}, got '
                         f'{profile!r}')
    if where == 'edges' and profile == 'damped_jerk':
        raise ValueError('damped_jerk takes @phases, not @edges')
    return profile, shaper, where


def _rounded(width: float) -> float:
    """Relative half-width of a frequency range rounded up to _WIDTH_STEP (0 stays 0)."""
    return math.ceil(width / _WIDTH_STEP - 1e-9) * _WIDTH_STEP


@lru_cache(maxsize=256)
def _robust_vtol(name: str, width: float) -> float:
    """Vtol of the EI-family shaper `name` for the relative half-width (DEFAULT_VTOL at 0)."""
    return robust_vtol(name, width) if width > 0.0 else DEFAULT_VTOL


def band_parts(name: str, low: Sequence[Mode], high: Sequence[Mode]
               ) -> List[Tuple[Mode, Shaper]]:
    """
    Shaper `name` of each mode for its frequency range [low_k, high_k] (Hz), with its mode.

    EI-family shapers are designed at the range's centre with the Vtol minimising their
    worst residual over it (half-width rounded up to 0.5 %); the others at its centre.
    """
    if name == 'none':
        return []
    parts = []
    for bottom, top in zip(low, high):
        centre = 0.5 * (bottom.frequency_hz + top.frequency_hz)
        mode = Mode(centre, 0.5 * (bottom.damping + top.damping))
        vtol = DEFAULT_VTOL
        if name in EI_SHAPERS:
            vtol = _robust_vtol(name, _rounded((top.frequency_hz - centre) / centre))
        parts.append((mode, shaper_for_modes(name, (mode,), vtol)))
    return parts


def damped_jerk_steps(mode: Mode, change: float, max_jerk: float,
                      steps: int = DAMPED_JERK_STEPS) -> Tuple[Shaper, float]:
    """
    Return the damped-jerk filter of an acceleration step as a staircase: (shaper, h in s).

    Béarée's damped-jerk profile (THEORY.md) smooths an acceleration step of `change` by the
    truncated exponential c e^(-z w t) over m damped periods, whose zeros sit on the mode's
    poles. Here the exponential is sampled: a box of h = m Td / N then N impulses
    A_k = q^k / sum q^i at k h, q = e^(-z w h): the jerk is a decaying staircase, the
    reference stays piecewise polynomial, and the mode is still cancelled exactly (at
    s = -z w + j wd, sum A_k e^(-s k h) is proportional to sum_k e^(-j 2 pi m k / N) = 0 for
    N not dividing m). The peak jerk |change| A_0 / h tends to the exponential's k |change| /
    (m Td) as N grows; m is the smallest window holding it within `max_jerk` (unit/s^3).
    """
    m = 1
    while True:
        count = max(int(steps), m + 1)
        h = m * mode.damped_period / count
        weights = np.exp(-mode.damping * mode.omega * h * np.arange(count))
        amplitudes = weights / weights.sum()
        if abs(change) * amplitudes[0] / h <= max_jerk * (1.0 + 1e-12):
            return Shaper(amplitudes, h * np.arange(count)), h
        m += 1


def convolved(shapers: Sequence[Shaper]) -> Shaper:
    """Return the cascade of `shapers` (identity for none)."""
    result = identity()
    for shaper in shapers:
        result = result.convolve(shaper)
    return result


@dataclass(frozen=True)
class ScheduledPlanner:
    """
    Plans rest-to-rest motions of a joint whose modes follow `schedule` (module docstring).

    `modes` are the schedule's base modes (increasing frequency); `scheduling` another
    joint's position at absolute times, None for the joint's own. ValueError on a bad method.
    """

    method: str
    limits: JointLimits
    modes: Tuple[Mode, ...]
    schedule: FrequencySchedule
    scheduling: Optional[Scheduling] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, 'modes', tuple(self.modes))
        object.__setattr__(self, 'plant', ScheduledAxis(self.modes, self.schedule))
        profile, shaper, where = parse_scheduled_method(self.method)
        object.__setattr__(self, '_parts', (profile, shaper, where))
        if where is None:
            MotionPlanner(profile, self.limits, self.modes, shaper)

    def describe(self, motion: Optional[ShapedMotion] = None) -> str:
        """One line: the method and the schedule."""
        return f'{self.method} ({self.schedule.describe()})'

    def hold(self, position: float, time: float) -> ShapedMotion:
        """Return a motion resting at `position` from `time` on."""
        return MotionPlanner('ruckig', self.limits).hold(position, time)

    @property
    def scheduling_joint(self) -> Optional[str]:
        """Return the scheduling joint while its motion is not given (following), or None."""
        return self.schedule.joint if self.scheduling is None else None

    def following(self, motion: ShapedMotion) -> 'ScheduledPlanner':
        """Return this planner with the scheduling position read from `motion` (another joint)."""
        return replace(self, scheduling=FollowedMotion(motion))

    def plan(self, start: float, goal: float, start_time: float = 0.0) -> ShapedMotion:
        """Plan the rest-to-rest motion from `start` to `goal` beginning at `start_time` (s)."""
        start, goal = float(start), float(goal)
        self.limits.check_position(start)
        self.limits.check_position(goal)
        profile, shaper, where = self._parts
        if where is None:
            return MotionPlanner(profile, self.limits, self.modes, shaper).plan(
                start, goal, start_time)
        if where in PIECEWISE:
            return self._plan_pieces(start, goal, start_time)
        low, high = self.move_range(start, goal, start_time, where)
        lowest, highest = self._band(low, high)
        modes = tuple(Mode(0.5 * (bottom.frequency_hz + top.frequency_hz), bottom.damping)
                      for bottom, top in zip(lowest, highest))
        vtol = DEFAULT_VTOL
        if shaper in EI_SHAPERS:
            width = max((top.frequency_hz - mode.frequency_hz) / mode.frequency_hz
                        for top, mode in zip(highest, modes))
            vtol = _robust_vtol(shaper, _rounded(width))
        return MotionPlanner(profile, self.limits, modes, shaper, vtol).plan(start, goal,
                                                                             start_time)

    # ----------------------------------------------------------------- where the move is
    def positions(self, motion: PiecewiseReference, times: np.ndarray) -> np.ndarray:
        """Scheduling positions at `times` (s) along `motion` (own) or of the other joint."""
        return self.trajectory(motion, times)[0]

    def trajectory(self, motion: PiecewiseReference, times: np.ndarray) -> np.ndarray:
        """Scheduling rows (position, velocity, acceleration) at `times` (s), (3, n)."""
        if self.scheduling is not None:
            return np.asarray(self.scheduling(times), dtype=float)[:3]
        return motion.derivatives(times, 3)

    def move_range(self, start: float, goal: float, start_time: float,
                   where: str) -> Tuple[float, float]:
        """Return the scheduling positions (low, high) of `where` in the move (`range`: all)."""
        if self.scheduling is None:
            points = {'start': (start, start), 'end': (goal, goal),
                      'mid': (0.5 * (start + goal),) * 2,
                      'range': (min(start, goal), max(start, goal))}
            return points[where]
        plain = MotionPlanner('ruckig', self.limits).plan(start, goal, start_time)
        times = np.linspace(plain.start_time, plain.end_time, 4 * _SAMPLES + 1)
        positions = np.asarray(self.scheduling(times), dtype=float)[0]
        picked = {'start': positions[:1], 'end': positions[-1:],
                  'mid': positions[len(positions) // 2:len(positions) // 2 + 1],
                  'range': positions}[where]
        return float(np.min(picked)), float(np.max(picked))

    def _band(self, low: float, high: float) -> Tuple[Tuple[Mode, ...], Tuple[Mode, ...]]:
        """Return the modes at the lowest and highest factors over positions [low, high]."""
        bottom, top = self.schedule.factor_range(low, high)
        middle = self.schedule.modes_at(self.modes, 0.5 * (low + high))
        bottom = np.broadcast_to(bottom, (len(self.modes),))
        top = np.broadcast_to(top, (len(self.modes),))
        return (tuple(Mode(m.frequency_hz * f, d.damping)
                      for m, f, d in zip(self.modes, bottom, middle)),
                tuple(Mode(m.frequency_hz * f, d.damping)
                      for m, f, d in zip(self.modes, top, middle)))

    # ----------------------------------------------------------------- phases and edges
    def _plan_pieces(self, start: float, goal: float, start_time: float) -> ShapedMotion:
        """Return the phase- or edge-wise shaped motion (reference limits lowered to fit)."""
        profile = self._parts[0]
        velocity, acceleration, jerk = self.limits.as_tuple()
        planner = ReferencePlanner('ruckig', velocity, acceleration,
                                   jerk if profile == 'ruckig' else math.inf)
        limits = replace(self.limits, max_jerk=math.inf) if profile == 'trapezoid' \
            else self.limits
        for _ in range(_LOWERINGS):
            motion = self._aligned(planner, limits, start, goal, start_time)
            if motion is not None and not motion.limit_violations():
                return motion
            planner = replace(planner, max_acceleration=planner.max_acceleration * 0.8,
                              max_jerk=planner.max_jerk * 0.8)
        raise RuntimeError(f'no {self.method} motion from {start} to {goal} holds the limits')

    def _aligned(self, planner: ReferencePlanner, limits: JointLimits, start: float,
                 goal: float, start_time: float) -> Optional[ShapedMotion]:
        """Return the motion ending at `goal` (its reference's goal corrected), or None."""
        target, distance = goal, max(abs(goal - start), 1e-300)
        for _ in range(_TUNINGS):
            reference = planner.plan((start, 0.0, 0.0), target, start_time)
            edges = reference_edges(reference)
            if not edges:
                return ShapedMotion(reference, planner, limits, start_time=start_time)
            filters = aligned(edges, self._filters(edges, reference, None))
            output = shaped_reference(reference, edges, filters)
            filters = aligned(edges, self._filters(edges, output, filters))
            output = shaped_reference(reference, edges, filters)
            if self._parts[2] == 'edges':
                for _ in range(_PLANT_PASSES):
                    filters = aligned(edges, self._on_plant(edges, filters, output))
                    output = shaped_reference(reference, edges, filters)
            target -= output.final_position - goal
        # the filters fixed: the reference's goal corrected until the output ends at the goal
        for _ in range(_GOAL_ITERATIONS):
            reference = planner.plan((start, 0.0, 0.0), target, start_time)
            edges = reference_edges(reference)
            if len(edges) != len(filters):
                return None
            output = shaped_reference(reference, edges, aligned(edges, filters))
            error = output.final_position - goal
            if abs(error) <= _GOAL_TOLERANCE * distance:
                return ShapedMotion(replace(output, final=goal), planner, limits,
                                    start_time=start_time)
            target -= error
        return None

    def _filters(self, edges: Sequence[Edge], motion: PiecewiseReference,
                 previous: Optional[Sequence[EdgeFilter]]) -> List[EdgeFilter]:
        """
        Each edge's filter, tuned where its output happens along `motion`.

        First pass (`previous` None): over the reference edge plus one period at the base
        frequency; then over the output span of the previous filters. `phases` tunes one
        filter per phase, over the union of its edges' spans.
        """
        period = self.modes[0].damped_period
        spans = []
        for k, edge in enumerate(edges):
            if previous is None:
                spans.append((edge.start, edge.start + edge.width + period))
            else:
                spans.append(previous[k].span(edge))
        groups = phases(edges) if self._parts[2] == 'phases' else list(range(len(edges)))
        designed = {}
        for group in sorted(set(groups)):
            members = [k for k, g in enumerate(groups) if g == group]
            first = min(spans[k][0] for k in members)
            last = max(spans[k][1] for k in members)
            change = max(abs(edges[k].change) for k in members)
            designed[group] = self._filter(motion, first, last, change)
        return [designed[g] for g in groups]

    def _on_plant(self, edges: Sequence[Edge], filters: Sequence[EdgeFilter],
                  output: PiecewiseReference) -> List[EdgeFilter]:
        """
        Return the edges' filters fitted to the scheduled plant along `output`'s trajectory.

        Times: each mode's shaper (and the box) is laid out in that mode's phase
        Phi(t) = int wd(s(t)) dt from the edge's first impulse, so an impulse designed at
        wd tau falls where the phase has advanced by wd tau (the frequency drifting under
        it). Amplitudes (all but the EI family, whose robustness is their point): along the
        trajectory the plant is linear, each delayed copy k of edge e leaves a final state
        z_ek, and the move ends without vibration when sum_e sum_k A_ek z_ek = 0 (it ends at
        rest: no static deflection). Non-negative amplitudes, each edge's summing to 1 (heavy
        rows), by least squares (NNLS) pulled lightly towards the tuned ones; kept only if
        they leave less.
        """
        low, high = self._move_range_of(output)
        step = min(_PLANT_STEP, min(m.damped_period for m in self._band(low, high)[1])
                   / _PLANT_SAMPLES)
        end = output.end_time
        times = np.append(np.arange(output.start_time, end, step), end)
        times = times[np.concatenate([[True], np.diff(times) > 1e-9 * step])]
        rows = self.trajectory(output, times)
        factors = np.broadcast_to(self.schedule.factor_at(rows[0]),
                                  (len(times), len(self.modes)))
        damped = factors * np.array([m.damped_omega for m in self.modes])
        phase = np.concatenate([np.zeros((1, len(self.modes))), np.cumsum(
            0.5 * (damped[1:] + damped[:-1]) * np.diff(times)[:, None], axis=0)])
        profile, name = self._parts[:2]
        weights = self.plant.end_weights(times, rows, float(np.max(np.abs(rows[2]))))
        final = self.schedule.modes_at(self.modes, float(rows[0, -1]))
        omega = np.array([m.omega for m in final])
        result = []
        for edge, edge_filter in zip(edges, filters):
            first = edge.start + edge_filter.delay
            span = edge_filter.span(edge)
            lowest, highest = self._band(*_extent(self.positions(
                output, np.linspace(span[0], span[1], _SAMPLES))))
            shaped = 1 if profile == 'jerk_limited' else 0
            box = edge_filter.box
            if box > 0.0:
                middle = 0.5 * (lowest[0].damped_period + highest[0].damped_period)
                periods = max(1, round(box / middle))
                box = self._warped(phase[:, 0], times, first, [0.0, 2.0 * math.pi * periods])[1]
                while box < abs(edge.change) / self.limits.max_jerk:
                    periods += 1
                    box = self._warped(phase[:, 0], times, first,
                                       [0.0, 2.0 * math.pi * periods])[1]
            parts = band_parts(name, lowest[shaped:], highest[shaped:])
            shaper = convolved([Shaper(part.amplitudes, self._warped(
                phase[:, shaped + k], times, first, mode.damped_omega * part.times))
                for k, (mode, part) in enumerate(parts)])
            result.append(EdgeFilter(shaper, box, edge_filter.delay))
        if name in EI_SHAPERS or name == 'none':
            return result
        return self._fitted(edges, result, times, weights, omega)

    @staticmethod
    def _warped(phase: np.ndarray, times: np.ndarray, first: float,
                advances: ArrayLike) -> np.ndarray:
        """Delays (s) after `first` at which the phase has advanced by `advances` (rad)."""
        start = np.interp(first, times, phase)
        reach = start + np.asarray(advances, dtype=float)
        last = phase[-1]
        # beyond the grid the phase goes on at its last rate
        rate = (phase[-1] - phase[-2]) / (times[-1] - times[-2])
        inside = np.interp(np.minimum(reach, last), phase, times)
        delays = np.where(reach > last, times[-1] + (reach - last) / rate, inside) - first
        delays[0] = 0.0
        return np.maximum.accumulate(np.maximum(delays, 0.0))

    def _fitted(self, edges: Sequence[Edge], filters: Sequence[EdgeFilter],
                times: np.ndarray, weights: np.ndarray, omega: np.ndarray) -> List[EdgeFilter]:
        """Return the filters with their amplitudes solved on the plant (see _on_plant)."""
        columns, owners = [], []
        for index, (edge, edge_filter) in enumerate(zip(edges, filters)):
            starts = edge.start + edge_filter.delay + edge_filter.shaper.times
            inputs = _ramp_inputs(times, times[None, :] - starts[:, None],
                                  edge_filter.width(edge), edge.change)
            columns.append(np.einsum('nkij,mnj->mki', weights, inputs))  # (copies, K, 2)
            owners += [index] * len(starts)
        owners = np.array(owners)
        # every mode's final (e, e' / w) relative to the static deflection of a full change
        change = max(abs(edge.change) for edge in edges)
        scale = omega ** 2 / (np.maximum(np.abs(self.plant.participation), 1e-300) * change)
        states = np.concatenate(columns) * np.stack([scale, scale / omega], axis=-1)[None]
        matrix = states.reshape(len(owners), -1).T
        own = np.concatenate([f.shaper.amplitudes for f in filters])
        sums = (owners[None, :] == np.arange(len(edges))[:, None]).astype(float)
        system = np.vstack([matrix, _PULL * np.eye(len(own)), _HEAVY * sums])
        target = np.concatenate([np.zeros(matrix.shape[0]), _PULL * own,
                                 np.full(len(edges), _HEAVY)])
        amplitudes, _ = nnls(system, target)
        if np.linalg.norm(matrix @ amplitudes) >= np.linalg.norm(matrix @ own):
            return list(filters)
        result = []
        for index, edge_filter in enumerate(filters):
            mine = amplitudes[owners == index]
            if not mine.sum() > 0.0:
                result.append(edge_filter)
                continue
            result.append(EdgeFilter(Shaper(mine / mine.sum(), edge_filter.shaper.times),
                                     edge_filter.box, edge_filter.delay))
        return result

    def _move_range_of(self, output: PiecewiseReference) -> Tuple[float, float]:
        """Scheduling positions (low, high) along `output`."""
        times = np.linspace(output.start_time, output.end_time, 4 * _SAMPLES + 1)
        return _extent(self.positions(output, times))

    def _filter(self, motion: PiecewiseReference, first: float, last: float,
                change: float) -> EdgeFilter:
        """Return the filter for the frequencies at the scheduling positions in [first, last]."""
        positions = self.positions(motion, np.linspace(first, last, _SAMPLES))
        lowest, highest = self._band(float(np.min(positions)), float(np.max(positions)))
        profile, shaper = self._parts[:2]
        box, first = 0.0, []
        if profile in ('jerk_limited', 'damped_jerk'):
            middle = Mode(0.5 * (lowest[0].frequency_hz + highest[0].frequency_hz),
                          lowest[0].damping)
            if profile == 'jerk_limited':
                periods = max(1, math.ceil(change / (self.limits.max_jerk
                                                     * middle.damped_period) - 1e-9))
                box = periods * middle.damped_period
            else:
                staircase, box = damped_jerk_steps(middle, change, self.limits.max_jerk)
                first = [staircase]
            lowest, highest = lowest[1:], highest[1:]
        return EdgeFilter(convolved(first + [part for _, part in band_parts(shaper, lowest,
                                                                            highest)]), box)


def _ramp_inputs(times: np.ndarray, u: np.ndarray, width: float, change: float) -> np.ndarray:
    """Cubic inputs (copies, N, 4) of acceleration ramps `change` x clip(u / width, 0, 1)."""
    after = np.maximum(u, 0.0)
    if width > 0.0:
        inside = np.minimum(after, width)
        late = after - inside
        a = change * inside / width
        v = change * (inside ** 2 / (2.0 * width) + late)
        p = change * (inside ** 3 / (6.0 * width) + inside ** 2 * late / (2.0 * width)
                      + late ** 2 / 2.0)
    else:
        a = change * (u > 0.0)
        v = change * after
        p = change * after ** 2 / 2.0
    return np.stack([cubic_inputs(times, p[k], v[k], a[k]) for k in range(len(u))])


def _extent(values: np.ndarray) -> Tuple[float, float]:
    """Return (min, max) of `values`."""
    return float(np.min(values)), float(np.max(values))
