"""
The `auto` method: the motion with the smallest worst-case settle time over a frequency band.

For given limits, modes, settle tolerance and relative frequency uncertainty u, `AutoPlanner`
builds every candidate of a fixed family (below), predicts its settle time on plants whose mode
frequencies are the model's times each factor of a sample of [1 - u, 1 + u] (edges and interior
points: the settle time is not monotone in the error), and keeps the candidate whose worst case
is smallest. Every candidate honours every limit of the joint.

Candidates:
- `MotionPlanner` configurations: `ruckig` and `quintic`; `jerk_limited` and `damped_jerk` with
  m = 1, 2 damped periods or the planner's own tuning; `trapezoid` and `cubic` only without a
  jerk limit; each with no shaper, ZV, MZV, ZVD, ZVDD, or the extra-insensitive family (EI,
  2-hump and 3-hump EI) at the default Vtol and, under uncertainty, at the Vtol that minimises
  the family's worst undamped residual over the band. The profile cancels the first mode, the
  shaper the others; for the smoothed profiles the shaper may also be stacked on the first mode
  (design modes (m1, m1, m2, ...): the planner tunes its smoothing to m1 and shapes every mode),
  which widens the band around m1.
- `ruckig` whose reference limits are fitted to the shaper (profile `ruckig_fitted`), for every
  shaper above and, with the exact model, negative-impulse ZV shapers (`negative_zv`: n = 1 is
  the unity-magnitude UM-ZV, a third shorter than ZV). The output of a shaper is
  sum A_i q(t - t_i): where the copies' jerk (acceleration) pulses do not add up it peaks below
  the reference's, and it never exceeds sum |A_i| times it. So the reference's acceleration and
  jerk limits are searched, on a logarithmic scale between 1 / sum |A_i| and 1 / max |A_i|
  times the joint's, along a few rays, for the fastest move whose output meets the joint's
  limits (acceleration is piecewise linear and jerk piecewise constant between event times, so
  checking those instants is exact; the winner is checked by `ShapedMotion.limit_violations`
  too); velocity is never raised (with a rest-to-rest ruckig reference, whose velocity rises
  then falls, even the negative shapers keep the output velocity within it). The motion
  replans with the fitted limits, its output checked against the joint's.
- `optimal` (unless AutoPlanner(optimal=False)): the shortest move with a piecewise-constant
  jerk on a grid (64 intervals; for long moves fine ones over both acceleration phases and one
  cruise interval) whose residual envelope at the end is at most half the tolerance on every
  plant of the band, found by bisection on the duration with one linear program per step
  (scipy's HiGHS): |j| <= J, |a| <= A at the knots (exact, a is piecewise linear), 0 <= v <= V
  at knots and mid-intervals with a margin of J h^2 / 32 (the velocity is then checked exactly),
  rest to rest, and the residual of every mode, linear in the jerks, within a square inside the
  allowed circle. It spends the tolerance instead of cancelling exactly, and needs no filter:
  the cancellation is in the reference itself, so a replan mid-move (ShapedMotion.replanned)
  continues with plain ruckig and no longer cancels the modes. Use optimal=False where goals
  change during moves.

Prediction is cheap, and exact except for one approximation: a smoothed profile with a shaper
is predicted from its tuning without the shaper (m and the reference acceleration), while its
planner tunes with the shaper in place and may pick a slightly different motion; the re-check
below runs on the planned motion itself. The plants are linear and the settle time depends
only on the plant state at the end of the motion (`metrics.settle_delay`): each unshaped
motion is simulated once per plant (all plants on one grid, the motion evaluated once), and a
shaper (A_i, t_i) of length t_n turns its end state x into sum_i A_i Phi(t_n - t_i) x, Phi
the plant's free transition matrix. Candidates are visited in order of duration (or of a lower
bound of it for the fitted ones, which are built only when reached) and dropped as soon as that
duration, or one plant's settle time, reaches the best worst case found so far. The winner is
re-checked with the core's `settle_time` on its own motion (the number reported); near ties are
re-checked too.

The optimal candidate is built first (it usually wins and then prunes most others at once).

Cost: the shaper designs (EI family, numeric for damped modes) are made by `prepare()` (on the
first plan if not called before), 0.1 to 1 s; a plan then costs the optimal candidate's 9
linear programs (0.1-0.4 s), one simulation per unshaped motion reached and plant, the limit
search of the fitted candidates reached and the re-check: 0.2 to about 1 s in all
(`AutoChoice.elapsed_s`, the benchmark's plan ms).
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, replace
import math
import time as _time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog, minimize_scalar

from .flexible_axis import FlexibleAxis
from .limits import JointLimits, Mode
from .methods import MotionPlanner, SMOOTHED_PROFILES
from .metrics import default_step, settle_delay, settle_time, simulate_motion
from .reference import PiecewiseReference
from .shaped_motion import LIMIT_TOLERANCE, ReferencePlanner, ShapedMotion
from .shapers import _EI_UNDAMPED, custom, identity, Shaper, shaper_for_modes

BAND_POINTS = 7
"""Plant frequencies sampled across the uncertainty band (odd: the nominal is one of them)."""

DEFAULT_VTOL = 0.05
"""Vtol of the fixed EI methods (MotionPlanner's default)."""

FIXED_SHAPERS = ('none', 'zv', 'mzv', 'zvd', 'zvdd')
"""Shapers without a tunable parameter."""

EI_SHAPERS = ('ei', '2hump_ei', '3hump_ei')
"""Shapers of tunable robustness (Vtol)."""

NEGATIVE_SHAPERS = ('neg_zv',)
"""Shapers with negative impulses, offered on the fitted ruckig profile only."""

NEGATIVE_IMPULSES = (0.25, 0.5, 0.75, 1.0)
"""Negative impulses n of the neg_zv candidates (1: UM-ZV), offered with the exact model."""

PERIOD_CHOICES = (None, 1, 2)
"""Smoothing lengths tried for jerk_limited and damped_jerk (None: the planner's tuning)."""

FITTED = 'ruckig_fitted'
"""Profile name of the ruckig candidates whose reference limits are fitted to the shaper."""

OPTIMAL = 'optimal'
"""Profile name of the time-optimal jerk-bang candidate (linear program)."""

_UNDAMPED_IMPULSES = {'ei': 3, '2hump_ei': 4, '3hump_ei': 5}
_SEARCH_POINTS = 41
_RAY_GRID = (1.0, 0.75, 0.5, 0.25)
_RAY_BISECTIONS = 3
# Rays in (log a scale, log j scale) searched for the fitted limits: (start at the best point so
# far instead of the safe corner, direction).
_RAYS = ((False, (1.0, 1.0)), (False, (0.0, 1.0)), (False, (1.0, 0.0)),
         (True, (0.0, 1.0)), (True, (1.0, 0.0)), (True, (1.0, 1.0)))
_TIE = 1e-6
_OPTIMAL_INTERVALS = 64
_OPTIMAL_BISECTIONS = 8
_OPTIMAL_SHARE = 0.5
_REMEMBERED = 32


def negative_zv(mode: Mode, negative: float = 1.0) -> Shaper:
    """
    Negative-impulse ZV shaper: (1 + n)/2, -n, (1 + n)/2 at 0, tau, 2 tau (n = `negative`).

    wd tau = arccos(n / (1 + n)) gives zero residual; each impulse is weighted by e^{-z w t_i}
    for a damped mode (as the closed forms of shapers.py), then the sum set to 1. n = 1 is the
    unity-magnitude UM-ZV (length Td / 3), n -> 0 tends to ZV (Td / 2).
    """
    if not 0.0 < negative <= 1.0:
        raise ValueError(f'negative must satisfy 0 < negative <= 1, got {negative!r}')
    tau = math.acos(negative / (1.0 + negative)) / mode.damped_omega
    times = np.array([0.0, tau, 2.0 * tau])
    side = 0.5 * (1.0 + negative)
    return custom(np.array([side, -negative, side]) * np.exp(-mode.decay_rate * times), times)


def _design(name: str, modes: Sequence[Mode], vtol: float) -> Shaper:
    """Convolution of the per-mode shapers `name` (shapers.py's, or 'neg_zv' with n = vtol)."""
    if name not in NEGATIVE_SHAPERS:
        return shaper_for_modes(name, modes, vtol)
    result = identity()
    for mode in modes:
        result = result.convolve(negative_zv(mode, vtol))
    return result


@dataclass(frozen=True)
class Candidate:
    """
    One method auto may choose.

    `vtol` is the EI family's Vtol (fraction) or the neg_zv shaper's negative impulse;
    `stacked`: the shaper acts on the first mode too.
    """

    profile: str
    shaper: str = 'none'
    periods: Optional[int] = None
    vtol: float = DEFAULT_VTOL
    stacked: bool = False

    @property
    def label(self) -> str:
        """Name such as 'damped_jerk m=1+zv (also on mode 1)' or 'ruckig+ei(Vtol 1.2 %)'."""
        if self.profile == OPTIMAL:
            return 'optimal jerk-bang (residual <= tolerance / 2 on the band)'
        text = 'ruckig (fitted limits)' if self.profile == FITTED else self.profile
        if self.profile in SMOOTHED_PROFILES:
            text += ' m=auto' if self.periods is None else f' m={self.periods}'
        if self.shaper != 'none':
            text += f'+{self.shaper}'
            if self.shaper in EI_SHAPERS:
                text += f'(Vtol {100.0 * self.vtol:.3g} %)'
            if self.shaper in NEGATIVE_SHAPERS:
                text += f'(-{self.vtol:g})'
            if self.stacked:
                text += ' (also on mode 1)'
        return text

    def planner(self, limits: JointLimits, modes: Sequence[Mode]) -> MotionPlanner:
        """Return the MotionPlanner of this candidate (ValueError: fitted and optimal ones)."""
        if self.profile in (FITTED, OPTIMAL):
            raise ValueError(f'a {self.profile} candidate has no MotionPlanner')
        modes = tuple(modes)
        if self.stacked:
            modes = modes[:1] + modes
        return MotionPlanner(self.profile, limits, modes, self.shaper, self.vtol, self.periods)


@dataclass(frozen=True)
class Evaluation:
    """Settle times (s) of one candidate on the band's plants; worst is inf if cut short."""

    candidate: Candidate
    duration: float
    settles: Tuple[float, ...]
    worst: float

    @property
    def bound(self) -> float:
        """Return what the worst settle (s) is known to reach: itself once every plant ran."""
        return max(self.settles + (self.duration,)) if math.isinf(self.worst) else self.worst


@dataclass(frozen=True)
class AutoChoice:
    """Outcome of one auto plan: the motion, the winner, the runner-up and the cost."""

    motion: ShapedMotion
    best: Evaluation
    runner_up: Optional[Evaluation]
    factors: Tuple[float, ...]
    uncertainty: float
    candidates: int
    simulations: int
    elapsed_s: float

    def describe(self) -> str:
        """One line: which candidate won, its worst settle time, and the next best."""
        band = (f'over +-{100.0 * self.uncertainty:.3g} %' if self.uncertainty > 0.0
                else 'with the exact model')
        text = f'auto: {self.best.candidate.label}'
        if self.best.candidate.profile == FITTED:
            planner, limits = self.motion.planner, self.motion.limits
            text += (f' [reference a x{planner.max_acceleration / limits.max_acceleration:.2f},'
                     f' j x{planner.max_jerk / limits.max_jerk:.2f}]')
        text += f' (worst settle {self.best.worst:.3f} s {band}'
        other = self.runner_up
        if other is not None and math.isfinite(other.worst):
            text += f', next best {other.candidate.label} {other.worst:.3f} s'
        elif other is not None:
            text += f', next best {other.candidate.label} >= {other.bound:.3f} s'
        return text + f'; {self.candidates} candidates, {self.elapsed_s * 1e3:.0f} ms)'


def band_factors(uncertainty: float, points: int = BAND_POINTS) -> Tuple[float, ...]:
    """Plant frequency factors sampled over [1 - u, 1 + u], edges first, then the nominal."""
    if uncertainty == 0.0:
        return (1.0,)
    grid = np.linspace(1.0 - uncertainty, 1.0 + uncertainty, points)
    order = sorted(range(points), key=lambda i: (i not in (0, points - 1),
                                                 abs(grid[i] - 1.0) > 1e-12, i))
    return tuple(float(grid[i]) for i in order)


def robust_vtol(shaper: str, uncertainty: float) -> float:
    """Vtol (fraction) minimising the undamped residual's maximum over 1 +- uncertainty."""
    count = _UNDAMPED_IMPULSES[shaper]
    ratios = np.linspace(1.0 - uncertainty, 1.0 + uncertainty, _SEARCH_POINTS)

    def worst(vtol: float) -> float:
        design = custom(_EI_UNDAMPED[shaper](vtol), 0.5 * np.arange(count))
        return float(np.max(design.residual_vibration(ratios, 0.0)))

    found = minimize_scalar(worst, bounds=(1e-4, 0.3), method='bounded',
                            options={'xatol': 1e-5})
    return float(found.x)


class _Memo:
    """A motion whose evaluate() remembers its last grid: the band's plants share one."""

    def __init__(self, motion: ShapedMotion) -> None:
        self.motion = motion
        self.start_time, self.end_time = motion.start_time, motion.end_time
        self.start_position, self.goal = motion.start_position, motion.goal
        self._key: Optional[bytes] = None
        self._values: Optional[np.ndarray] = None

    def evaluate(self, times: ArrayLike) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        key = times.tobytes()
        if key != self._key:
            self._key, self._values = key, self.motion.evaluate(times)
        return self._values

    def event_times(self) -> np.ndarray:
        return self.motion.event_times()


@dataclass
class _Entry:
    """
    A candidate during prediction.

    Its shaper, unshaped motion and that motion's key, the full motion once built (fitted
    candidates), and `lower`, the duration (s) or, before a fitted candidate is built, a lower
    bound of it (inf once it proved unbuildable).
    """

    candidate: Candidate
    shaper: Shaper
    base: Optional[ShapedMotion] = None
    key: Tuple[object, ...] = ()
    motion: Optional[ShapedMotion] = None
    lower: float = 0.0


class AutoPlanner:
    """
    MotionPlanner-like planner of the `auto` method.

    `tolerance` is the settle tolerance on the deflection (joint unit), `uncertainty` the
    relative error of the mode frequencies the motion must withstand (0.1 = +-10 %; every mode
    of the plant is off by the same factor). `optimal` adds the time-optimal jerk-bang
    candidate, which cancels the modes in the reference itself: a replan of its motion
    mid-move (`ShapedMotion.replanned`) continues with plain ruckig and cancels nothing, so
    set it False where goals change during moves. Raises ValueError for bad arguments.
    Construction only validates and builds the band's plants (cheap): the shaper designs are
    made by `prepare()`, on the first plan at the latest (a node validates a configuration in
    its stream process and plans in another).
    """

    method = 'auto'

    def __init__(self, limits: JointLimits, modes: Sequence[Mode] = (),
                 tolerance: float = 1e-4, uncertainty: float = 0.0,
                 band_points: int = BAND_POINTS, optimal: bool = True) -> None:
        """Validate and build the band's plants (the shapers are designed by prepare())."""
        self.limits = limits
        self.modes = tuple(modes)
        tolerance, uncertainty = float(tolerance), float(uncertainty)
        if not (math.isfinite(tolerance) and tolerance > 0.0):
            raise ValueError(f'tolerance must be finite and > 0, got {tolerance!r}')
        if not (math.isfinite(uncertainty) and 0.0 <= uncertainty < 0.5):
            raise ValueError(f'uncertainty must satisfy 0 <= uncertainty < 0.5, got '
                             f'{uncertainty!r}')
        if not (isinstance(band_points, int) and band_points >= 3 and band_points % 2):
            raise ValueError(f'band_points must be an odd whole number >= 3, got '
                             f'{band_points!r}')
        self.tolerance, self.uncertainty, self.optimal = tolerance, uncertainty, bool(optimal)
        self.factors = band_factors(uncertainty, band_points)
        self.axes = tuple(FlexibleAxis.from_modes([m.scaled(x) for m in self.modes])
                          for x in self.factors) if self.modes else ()
        self.step = min(default_step(axis) for axis in self.axes) if self.axes else None
        self._designed: Optional[List[Tuple[Candidate, Shaper]]] = None
        self._fallback = MotionPlanner('ruckig', limits, self.modes)
        self._remembered: 'OrderedDict[int, Tuple[ShapedMotion, AutoChoice]]' = OrderedDict()
        self.last_choice: Optional[AutoChoice] = None

    def prepare(self) -> 'AutoPlanner':
        """Design the shapers of every candidate now (the costly part, done once)."""
        if self._designed is None:
            self._designed = self._make_candidates()
        return self

    @property
    def _candidates(self) -> List[Tuple[Candidate, Shaper]]:
        return self.prepare()._designed

    @property
    def candidates(self) -> Tuple[Candidate, ...]:
        """Every candidate this planner tries."""
        return tuple(candidate for candidate, _ in self._candidates)

    # ------------------------------------------------------------------ candidates
    def _make_candidates(self) -> List[Tuple[Candidate, Shaper]]:
        """Every (candidate, shaper of the modes it shapes) whose shaper can be designed."""
        if not self.modes:
            return []
        profiles: List[Tuple[str, Optional[int]]] = [('ruckig', None), (FITTED, None),
                                                     ('quintic', None)]
        if math.isinf(self.limits.max_jerk):
            profiles += [('trapezoid', None), ('cubic', None)]
        profiles += [(p, m) for p in SMOOTHED_PROFILES for m in PERIOD_CHOICES]
        shapers: List[Tuple[str, float]] = [(name, DEFAULT_VTOL) for name in FIXED_SHAPERS]
        for name in EI_SHAPERS:
            shapers.append((name, DEFAULT_VTOL))
            if self.uncertainty > 0.0:
                shapers.append((name, robust_vtol(name, self.uncertainty)))
        if self.uncertainty == 0.0:
            shapers += [(name, n) for name in NEGATIVE_SHAPERS for n in NEGATIVE_IMPULSES]
        result = []
        designed: Dict[Tuple[str, float, bool], Optional[Shaper]] = {}
        for profile, periods in profiles:
            smoothed = profile in SMOOTHED_PROFILES
            for name, vtol in shapers:
                if (profile == FITTED and name == 'none') or (
                        name in NEGATIVE_SHAPERS and profile != FITTED):
                    continue
                for stacked in ((False, True) if smoothed and name != 'none' else (False,)):
                    shaped = self.modes if (stacked or not smoothed) else self.modes[1:]
                    if name != 'none' and not shaped:
                        continue
                    key = (name, vtol, len(shaped) == len(self.modes))
                    if key not in designed:
                        try:
                            designed[key] = _design(name, shaped, vtol)
                        except RuntimeError:  # no damped EI design at this damping
                            designed[key] = None
                    if designed[key] is not None:
                        result.append((Candidate(profile, name, periods, vtol, stacked),
                                       designed[key]))
        return result

    # ------------------------------------------------------------------ planning
    def hold(self, position: float, time: float) -> ShapedMotion:
        """Return a motion resting at `position` from `time` on."""
        return self._fallback.hold(position, time)

    def plan(self, start: float, goal: float, start_time: float = 0.0) -> ShapedMotion:
        """Plan the best rest-to-rest motion from `start` to `goal` from `start_time` (s)."""
        return self.choose(start, goal, start_time).motion

    def choose(self, start: float, goal: float, start_time: float = 0.0) -> AutoChoice:
        """Plan and return the full choice (winner, runner-up, settle times, cost)."""
        began = _time.perf_counter()
        start, goal = float(start), float(goal)
        self.limits.check_position(start)
        self.limits.check_position(goal)
        if not self._candidates or abs(goal - start) <= 1e-12 * max(1.0, abs(start)):
            motion = self._fallback.plan(start, goal, start_time)
            best = Evaluation(Candidate('ruckig'), motion.duration, (), motion.duration)
            choice = AutoChoice(motion, best, None, self.factors, self.uncertainty, 1, 0,
                                _time.perf_counter() - began)
            return self._remember(choice)
        move = (start, goal, start_time)
        entries = self._entries(*move)
        predicted, simulations, best = [], 0, math.inf
        optimal = self._optimal(move) if self.optimal else None
        if optimal is not None:    # first: it usually wins, and then prunes the others early
            entry = _Entry(Candidate(OPTIMAL), identity(), optimal, _signature(optimal),
                           optimal, optimal.duration)
            predicted, simulations = self._predict([entry], move)
            best = predicted[0].worst
            entries.append(entry)
        more, count = self._predict(entries[:-1] if optimal is not None else entries, move,
                                    best)
        predicted = sorted(predicted + more, key=_rank)
        simulations += count
        best, runner_up, motion, checks = self._confirm(predicted, entries, move)
        choice = AutoChoice(motion, best, runner_up, self.factors, self.uncertainty,
                            len(entries), simulations + checks, _time.perf_counter() - began)
        return self._remember(choice)

    def _entries(self, start: float, goal: float, start_time: float) -> List[_Entry]:
        """Every candidate with its unshaped motion (fitted ones lazily), by duration bound."""
        bases: Dict[Tuple[str, Optional[int]], Optional[ShapedMotion]] = {}
        entries = []
        for candidate, shaper in self._candidates:
            if candidate.profile == FITTED:
                top = -math.log(float(np.max(np.abs(shaper.amplitudes))))
                fastest = self._ruckig((start, goal, start_time), (top, top))
                entries.append(_Entry(candidate, shaper,
                                      lower=fastest.duration + shaper.duration))
                continue
            key = (candidate.profile, candidate.periods)
            if key not in bases:
                modes = self.modes[:1] if candidate.profile in SMOOTHED_PROFILES else ()
                planner = MotionPlanner(candidate.profile, self.limits, modes,
                                        periods=candidate.periods)
                try:
                    bases[key] = planner.plan(start, goal, start_time)
                except RuntimeError:
                    bases[key] = None
            base = bases[key]
            if base is not None:
                entries.append(_Entry(candidate, shaper, base, _signature(base),
                                      lower=base.duration + shaper.duration))
        entries.sort(key=lambda entry: entry.lower)
        return entries

    def _ruckig(self, move: Tuple[float, float, float], scales: Tuple[float, float],
                shaper: Optional[Shaper] = None) -> ShapedMotion:
        """Plan ruckig with reference limits a, j times e^scales, then shape it."""
        velocity, acceleration, jerk = self.limits.as_tuple()
        start, goal, start_time = move
        planner = ReferencePlanner('ruckig', velocity, acceleration * math.exp(scales[0]),
                                   jerk * math.exp(scales[1]))
        return ShapedMotion(planner.plan((start, 0.0, 0.0), goal, start_time), planner,
                            self.limits, None, shaper or identity(), start_time=start_time)

    def _fits(self, motion: ShapedMotion) -> bool:
        """Exact a, j check of a shaped ruckig motion: a is piecewise linear, j constant."""
        events = motion.event_times()
        middles = 0.5 * (events[1:] + events[:-1])
        values = motion.evaluate(np.concatenate([events, middles]))
        scale = 1.0 + LIMIT_TOLERANCE
        return bool(np.max(np.abs(values[2])) <= self.limits.max_acceleration * scale
                    and np.max(np.abs(values[3][len(events):])) <= self.limits.max_jerk * scale)

    def _fit(self, entry: _Entry, move: Tuple[float, float, float]) -> None:
        """Build a fitted entry: the fastest fitting (a, j) scales found along the rays."""
        shaper = entry.shaper
        top = -math.log(float(np.max(np.abs(shaper.amplitudes))))
        safe = -math.log(float(np.sum(np.abs(shaper.amplitudes))))

        def along(origin: Tuple[float, float], ray: Tuple[float, float]
                  ) -> Optional[Tuple[ShapedMotion, Tuple[float, float]]]:
            """Return the farthest fitting point sampled on the ray from `origin` to the top."""
            reach = min((top - o) / r for o, r in zip(origin, ray) if r > 0.0)
            if reach <= 1e-9:
                return None

            def at(t: float) -> Tuple[ShapedMotion, Tuple[float, float]]:
                point = (origin[0] + t * reach * ray[0], origin[1] + t * reach * ray[1])
                return self._ruckig(move, point, shaper), point

            low, high, found = 0.0, None, None
            for t in _RAY_GRID:                     # the farthest fitting grid point
                candidate = at(t)
                if self._fits(candidate[0]):
                    low, found = t, candidate
                    break
                high = t
            for _ in range(_RAY_BISECTIONS if found is not None and high is not None else 0):
                middle = 0.5 * (low + high)
                candidate = at(middle)
                if self._fits(candidate[0]):
                    low, found = middle, candidate
                else:
                    high = middle
            return found

        best = self._ruckig(move, (safe, safe), shaper)
        where = (safe, safe)
        if not self._fits(best):  # cannot happen: peaks are at most sum |A_i| times
            best = None
        for from_best, ray in _RAYS:
            found = along(where if from_best else (safe, safe), ray)
            if found is not None and (best is None or found[0].duration < best.duration):
                best, where = found
        if best is None or best.limit_violations():
            entry.lower = math.inf
            return
        entry.motion = best
        entry.base = replace(best, shaper=identity())
        entry.key = _signature(entry.base)
        entry.lower = best.duration

    def _predict(self, entries: List[_Entry], move: Tuple[float, float, float],
                 best: float = math.inf) -> Tuple[List[Evaluation], int]:
        """Predicted settle times, best first (cut short: worst inf; `best`: to beat, s)."""
        ends: Dict[Tuple[object, int], np.ndarray] = {}
        memos: Dict[Tuple[object, ...], _Memo] = {}
        results = []
        for entry in entries:
            if entry.lower < best and entry.base is None:
                self._fit(entry, move)
            duration = entry.lower
            if duration >= best:
                if math.isfinite(duration):
                    results.append(Evaluation(entry.candidate, duration, (), math.inf))
                continue
            settles = []
            for index, axis in enumerate(self.axes):
                if (entry.key, index) not in ends:
                    memo = memos.setdefault(entry.key, _Memo(entry.base))
                    ends[(entry.key, index)] = simulate_motion(axis, memo, self.step).end_state
                state = _shaped_state(axis, ends[(entry.key, index)], entry.shaper)
                settles.append(duration + settle_delay(axis, state, self.tolerance))
                if settles[-1] >= best:
                    break
            worst = max(settles) if len(settles) == len(self.axes) else math.inf
            results.append(Evaluation(entry.candidate, duration, tuple(settles), worst))
            best = min(best, worst)
        results.sort(key=_rank)
        return results, len(ends)

    def _confirm(self, predicted: List[Evaluation], entries: List[_Entry],
                 move: Tuple[float, float, float]
                 ) -> Tuple[Evaluation, Optional[Evaluation], ShapedMotion, int]:
        """Re-check the best predictions with settle_time on their own motions."""
        built = {entry.candidate: entry.motion for entry in entries}
        checked: List[Tuple[Evaluation, ShapedMotion]] = []
        simulations = 0
        for evaluation in predicted:
            if checked and (evaluation.bound > checked[0][0].worst * (1.0 + _TIE)
                            or not math.isfinite(evaluation.worst)):
                break
            motion = built[evaluation.candidate]
            if motion is None:
                motion = evaluation.candidate.planner(self.limits, self.modes).plan(*move)
            worst, settles = self.worst_settle(motion)
            simulations += len(settles)
            checked.append((replace(evaluation, duration=motion.duration, settles=settles,
                                    worst=worst), motion))
            checked.sort(key=lambda item: _rank(item[0]))
        best, motion = checked[0]
        done = {item[0].candidate for item in checked}
        others = [item[0] for item in checked[1:]] + [e for e in predicted
                                                      if e.candidate not in done]
        runner_up = min(others, key=_rank, default=None)
        return best, runner_up, motion, simulations

    # ------------------------------------------------------------------ time-optimal
    def _optimal(self, move: Tuple[float, float, float]) -> Optional[ShapedMotion]:
        """
        Return the shortest jerk-bang motion whose residual holds on every plant, or None.

        Durations from ruckig's to two damped periods more are searched by bisection, each step
        one linear program (`_jerk_bang`).
        """
        start, goal, start_time = move
        jerk = self.limits.max_jerk
        if math.isinf(jerk):           # the acceleration-limited candidates are as good
            return None
        plain = self._ruckig(move, (0.0, 0.0))
        velocity, acceleration = plain.peaks()[:2]
        accelerating = velocity / acceleration + acceleration / jerk
        period = max(float(np.max(2.0 * math.pi / axis.damped_omegas)) for axis in self.axes)
        edge = accelerating + period
        low = plain.duration
        high = low + 2.0 * period
        if not high > low * (1.0 + 1e-3):
            return None
        distance = abs(goal - start)
        found = self._jerk_bang(distance, high, edge)
        if found is None:
            return None
        for _ in range(_OPTIMAL_BISECTIONS):
            middle = 0.5 * (low + high)
            attempt = self._jerk_bang(distance, middle, edge)
            if attempt is None:
                low = middle
            else:
                high, found = middle, attempt
        widths, jerks = found
        motion = self._jerk_bang_motion(move, widths, jerks)
        return None if motion is None or motion.limit_violations() else motion

    def _jerk_bang(self, distance: float, duration: float,
                   edge: float) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """
        Piecewise-constant jerk (interval widths, jerks) of a move of `duration`, or None.

        A linear program in the jerks: |j| <= J, |a| <= A at the knots (a is piecewise linear),
        0 <= v <= V at knots and mid-intervals (v is checked exactly afterwards), rest to rest over
        `distance`, and on every plant and mode a residual envelope of at most
        _OPTIMAL_SHARE x tolerance / (number of modes) at the end. Long moves get fine
        intervals over the `edge` (s) at both ends and one cruise interval (j = 0, a = 0).
        """
        velocity, acceleration, jerk = self.limits.as_tuple()
        half = _OPTIMAL_INTERVALS // 2
        if duration > 2.0 * edge:
            side = np.full(half, edge / half)
            widths = np.concatenate([side, [duration - 2.0 * edge], side])
            cruise = half
        else:
            widths = np.full(2 * half, duration / (2 * half))
            cruise = None
        count = len(widths)
        a = np.zeros((count + 1, count))
        v = np.zeros((count + 1, count))
        p = np.zeros((count + 1, count))
        for k, h in enumerate(widths):
            a[k + 1] = a[k]
            v[k + 1] = v[k] + a[k] * h
            p[k + 1] = p[k] + v[k] * h + a[k] * h * h / 2
            a[k + 1, k] += h
            v[k + 1, k] += h * h / 2
            p[k + 1, k] += h ** 3 / 6
        # v at the knots and mid-intervals: between them a parabola of curvature |j| <= J
        # rises at most J h^2 / 32 above the samples (h the fine width), kept as a margin.
        middle = v[:-1] + a[:-1] * (widths / 2)[:, None] + np.diag(widths ** 2 / 8)
        samples = np.vstack([v[1:-1], middle])
        fine = widths[0] if cruise is None else widths[cruise - 1]
        top = velocity - jerk * fine * fine / 32.0
        if top <= 0.0:
            return None
        rows, bounds = [a[1:-1], -a[1:-1], samples, -samples], [
            np.full(count - 1, acceleration), np.full(count - 1, acceleration),
            np.full(len(samples), top), np.zeros(len(samples))]
        starts = np.concatenate([[0.0], np.cumsum(widths)[:-1]])
        for axis in self.axes:
            share = _OPTIMAL_SHARE * self.tolerance / len(axis.modes)
            for rate, damped in zip(axis.decay_rates, axis.damped_omegas):
                weights = _residual_weights(rate - 1j * damped, starts, widths, duration)
                limit = share * damped / math.sqrt(2.0)
                rows += [weights.real[None], -weights.real[None], weights.imag[None],
                         -weights.imag[None]]
                bounds += [[limit]] * 4
        equalities = [a[-1], v[-1], p[-1]]
        targets = [0.0, 0.0, distance]
        if cruise is not None:
            equalities.append(a[cruise])
            targets.append(0.0)
        # Scaled problem: unknowns j / J in [-1, 1], every row divided by its bound.
        upper = np.vstack(rows) * jerk
        scales = np.concatenate(bounds)
        scales = np.where(scales > 0.0, scales, velocity)
        equal = np.vstack(equalities)
        equal_scale = np.array([acceleration, velocity, distance, acceleration][:len(targets)])
        box = [(-1.0, 1.0)] * count
        if cruise is not None:
            box[cruise] = (0.0, 0.0)
        result = linprog(np.zeros(count), A_ub=upper / scales[:, None],
                         b_ub=np.concatenate(bounds) / scales,
                         A_eq=equal * jerk / equal_scale[:, None],
                         b_eq=np.array(targets) / equal_scale, bounds=box, method='highs')
        if result.status != 0:
            return None
        jerks = np.clip(result.x, -1.0, 1.0) * jerk
        # Meet the equalities to rounding (the solver's tolerance is ~1e-7) by the least change
        # of the jerks that are not at their bound.
        free = np.abs(jerks) < jerk * (1.0 - 1e-9)
        if cruise is not None:
            free[cruise] = False
        if np.any(free):
            change = np.linalg.lstsq(equal[:, free], np.array(targets) - equal @ jerks,
                                     rcond=None)[0]
            jerks[free] += change
        jerks = np.clip(jerks, -jerk, jerk)
        return widths, jerks

    def _jerk_bang_motion(self, move: Tuple[float, float, float], widths: np.ndarray,
                          jerks: np.ndarray) -> Optional[ShapedMotion]:
        """Build the motion of a jerk-bang solution; None if its velocity peaks break the limit."""
        start, goal, start_time = move
        sign = 1.0 if goal >= start else -1.0
        rows, states = [], [0.0, 0.0, 0.0]
        limit = self.limits.max_velocity * (1.0 + LIMIT_TOLERANCE)
        for h, j in zip(widths, jerks):
            p, v, acc = states
            rows.append([sign * p, sign * v, sign * acc / 2.0, sign * j / 6.0, 0.0, 0.0])
            if j != 0.0 and 0.0 < -acc / j < h and abs(v - acc * acc / (2.0 * j)) > limit:
                return None                                 # peak of v inside the interval
            states = [p + v * h + acc * h * h / 2 + j * h ** 3 / 6, v + acc * h + j * h * h / 2,
                      acc + j * h]
        coefficients = np.array(rows)
        coefficients[-1, 0] += (goal - start) - sign * states[0]   # pin the end point
        breaks = start_time + np.concatenate([[0.0], np.cumsum(widths)])
        reference = PiecewiseReference(breaks, coefficients, start)
        planner = ReferencePlanner('ruckig', *self.limits.as_tuple())
        return ShapedMotion(reference, planner, self.limits, start_time=start_time)

    # ------------------------------------------------------------------ reporting
    def _remember(self, choice: AutoChoice) -> AutoChoice:
        self.last_choice = choice
        self._remembered[id(choice.motion)] = (choice.motion, choice)
        while len(self._remembered) > _REMEMBERED:
            self._remembered.popitem(last=False)
        return choice

    def describe(self, motion: Optional[ShapedMotion] = None) -> str:
        """One line: the planner, or for a motion it planned why that candidate won."""
        if motion is not None:
            entry = self._remembered.get(id(motion))
            if entry is not None and entry[0] is motion:
                return entry[1].describe()
        band = f'+-{100.0 * self.uncertainty:.3g} %' if self.uncertainty else 'exact model'
        # (the count once prepared: describing never designs)
        count = '' if self._designed is None else f', {len(self._designed)} candidates'
        return f'auto (tolerance {self.tolerance:.3g}, {band}{count})'

    def worst_settle(self, motion: ShapedMotion) -> Tuple[float, Tuple[float, ...]]:
        """Worst and per-plant settle times (s) of any motion on this planner's band."""
        memo = _Memo(motion)
        settles = tuple(settle_time(axis, memo, self.tolerance, self.step)
                        for axis in self.axes)
        return max(settles), settles


def _rank(evaluation: Evaluation) -> Tuple[float, float]:
    """Sort key: worst settle (s), or for a candidate cut short the bound it is known to reach."""
    return evaluation.bound, evaluation.duration


def _signature(motion: ShapedMotion) -> Tuple[object, ...]:
    """Identity of an unshaped motion: reference data and smoothing."""
    reference = motion.reference
    return (reference.breaks.tobytes(), reference.coefficients.tobytes(), reference.origin,
            motion.smoothing)


def _shaped_state(axis: FlexibleAxis, state: np.ndarray, shaper: Shaper) -> np.ndarray:
    """Plant state at the end of the shaped motion from the unshaped motion's end `state`."""
    result = np.zeros_like(state)
    for amplitude, gap in zip(shaper.amplitudes, shaper.duration - shaper.times):
        moved = state if gap <= 0.0 else axis.step_matrices(float(gap))[0] @ state
        result += amplitude * moved
    return result


def _residual_weights(mu: complex, starts: np.ndarray, widths: np.ndarray,
                      duration: float) -> np.ndarray:
    """
    Weights w_k with Z = sum_k w_k j_k for a piecewise-constant jerk j_k on [t_k, t_k + h_k].

    Z = integral of a(t) e^{mu (t - T)} dt (mu = s - j wd, T = duration): the end residual of a
    mode e'' + 2 z w e' + w^2 e = -a, whose envelope at the end is |Z| / wd.
    """
    x = mu * widths
    small = np.abs(x) < 1e-2
    ramp = np.where(small, widths ** 2 * (0.5 + x / 3 + x ** 2 / 8 + x ** 3 / 30),
                    (np.exp(x) * (x - 1.0) + 1.0) / np.where(small, 1.0, mu * mu))
    after = np.maximum(duration - starts - widths, 0.0)
    return (np.exp(mu * (starts - duration)) * ramp
            - widths * np.expm1(-mu * after) / mu)
