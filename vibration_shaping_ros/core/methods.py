"""
Methods: a profile (reference family + smoothing filter) and an input shaper, as one planner.

| profile        | reference                          | smoothing filter                  |
|----------------|------------------------------------|-----------------------------------|
| `cubic`        | cubic polynomial (eq. 6)           | none (jerk unbounded at the ends) |
| `quintic`      | quintic polynomial (eq. 10)        | none                              |
| `trapezoid`    | acceleration-limited (eq. 12-13)   | none (jerk unbounded)             |
| `ruckig`       | ruckig, time-optimal jerk-limited  | none                              |
| `jerk_limited` | acceleration-limited               | box of m Td (first mode)          |
| `damped_jerk`  | acceleration-limited               | truncated exponential of m Td     |

The shaper (`+zv`, `+zvd`, ...) cancels the modes the profile does not: all modes for the first
four profiles, every mode but the first for `jerk_limited` and `damped_jerk`.

Jerk tuning (THEORY.md section 3): `jerk_limited` takes the smallest m for which the jerk limit
holds at full acceleration; `damped_jerk` may also lower the reference acceleration to
Jmax Tj / k and takes the faster of the two. A planner with a fixed `periods` lowers the
acceleration as far as that m needs. All check the exact peak jerk of the filtered
motion, so short moves whose phases overlap still honour the limit.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import List, Optional, Sequence, Tuple

from .limits import JointLimits, Mode
from .reference import PiecewiseReference, trapezoid_pieces
from .shaped_motion import (LIMIT_TOLERANCE, ReferencePlanner, ShapedMotion,
                            step_jerk_peak)
from .shapers import shaper_for_modes, SHAPER_NAMES
from .smoothing import SmoothingFilter

PROFILES = ('cubic', 'quintic', 'trapezoid', 'ruckig', 'jerk_limited', 'damped_jerk')
"""Profile names, in the order of the paper."""

SMOOTHED_PROFILES = ('jerk_limited', 'damped_jerk')
"""Profiles whose smoothing filter cancels the first mode."""

UNBOUNDED_JERK_PROFILES = ('cubic', 'trapezoid')
"""Profiles whose acceleration jumps: the jerk limit cannot hold."""


def shaped_modes(profile: str, modes: Sequence[Mode]) -> Tuple[Mode, ...]:
    """Return the modes a profile's shaper cancels: all, or all but the first when smoothed."""
    return tuple(modes[1:] if profile in SMOOTHED_PROFILES else modes)


def parse_method(text: str) -> Tuple[str, str]:
    """'damped_jerk+zv' -> ('damped_jerk', 'zv'); 'ruckig' -> ('ruckig', 'none')."""
    profile, plus, shaper = str(text).strip().partition('+')
    if plus and not shaper:
        raise ValueError(f"method {text!r} names no shaper after '+'")
    shaper = shaper or 'none'
    if profile not in PROFILES:
        raise ValueError(f'unknown profile {profile!r}; choose one of {", ".join(PROFILES)}')
    if shaper not in SHAPER_NAMES:
        raise ValueError(f'unknown shaper {shaper!r}; choose one of {", ".join(SHAPER_NAMES)}')
    return profile, shaper


@dataclass(frozen=True)
class MotionPlanner:
    """
    Plans rest-to-rest motions of one joint with one method.

    Guarantees (checked by the tests): the motion starts and ends at rest, ends exactly at the
    goal, and never exceeds the velocity, acceleration and position limits; the jerk limit holds
    too except for the profiles in UNBOUNDED_JERK_PROFILES. Raises ValueError for an unknown
    profile or shaper, or a smoothed profile without a mode.
    """

    profile: str
    limits: JointLimits
    modes: Tuple[Mode, ...] = ()
    shaper: str = 'none'
    vtol: float = 0.05
    periods: Optional[int] = None
    """Smoothing length in damped periods of the first mode; None = tuned per move."""

    def __post_init__(self) -> None:
        parse_method(f'{self.profile}+{self.shaper}')
        object.__setattr__(self, 'modes', tuple(self.modes))
        if self.profile in SMOOTHED_PROFILES and not self.modes:
            raise ValueError(f'profile {self.profile} needs at least one mode')
        if self.periods is not None and not (isinstance(self.periods, int)
                                             and self.periods >= 1):
            raise ValueError(f'periods must be a whole number >= 1, got {self.periods!r}')
        object.__setattr__(self, '_shaper', shaper_for_modes(
            self.shaper, shaped_modes(self.profile, self.modes), self.vtol))

    @classmethod
    def from_method(cls, method: str, limits: JointLimits,
                    modes: Sequence[Mode]) -> 'MotionPlanner':
        """From a method string such as 'ruckig+zvd'."""
        profile, shaper = parse_method(method)
        return cls(profile, limits, tuple(modes), shaper)

    @property
    def shaper_impulses(self) -> int:
        """Return the number of impulses of the shaper this planner applies (1: none)."""
        return len(self._shaper.times)

    @property
    def method(self) -> str:
        """'profile' or 'profile+shaper'."""
        return self.profile if self.shaper == 'none' else f'{self.profile}+{self.shaper}'

    def describe(self, motion: Optional[ShapedMotion] = None) -> str:
        """One line naming the method and, for a planned motion, its tuning."""
        text = self.method
        if motion is not None and motion.smoothing is not None:
            periods = motion.smoothing.length / self.modes[0].damped_period
            text += (f' (Tj = {motion.smoothing.length * 1e3:.1f} ms = {periods:.0f} Td, '
                     f'reference acceleration {motion.planner.max_acceleration:.4g})')
        return text

    def hold(self, position: float, time: float) -> ShapedMotion:
        """Return a motion resting at `position` from `time` on."""
        return ShapedMotion(PiecewiseReference.at_rest(position, time),
                            self.reference_planner(), self.limits,
                            start_time=time)

    def plan(self, start: float, goal: float, start_time: float = 0.0) -> ShapedMotion:
        """Plan the rest-to-rest motion from `start` to `goal` beginning at `start_time` (s)."""
        start, goal = float(start), float(goal)
        self.limits.check_position(start)
        self.limits.check_position(goal)
        if self.profile in SMOOTHED_PROFILES:
            return self._plan_smoothed(start, goal, start_time)
        return self._motion(self._reference_planner(self.limits.max_acceleration), None,
                            start, goal, start_time)

    @property
    def output_limits(self) -> JointLimits:
        """Return the limits of its motions (no jerk limit for UNBOUNDED_JERK_PROFILES)."""
        if self.profile in UNBOUNDED_JERK_PROFILES:
            return replace(self.limits, max_jerk=math.inf)
        return self.limits

    def reference_planner(self) -> ReferencePlanner:
        """Return the planner of this method's references at full acceleration (replans)."""
        return self._reference_planner(self.limits.max_acceleration)

    def _reference_planner(self, acceleration: float) -> ReferencePlanner:
        limits = self.limits
        if self.profile in ('cubic', 'quintic'):
            return ReferencePlanner(self.profile, limits.max_velocity, acceleration,
                                    limits.max_jerk)
        jerk = limits.max_jerk if self.profile == 'ruckig' else math.inf
        return ReferencePlanner('ruckig', limits.max_velocity, acceleration, jerk)

    def _motion(self, planner: ReferencePlanner, smoothing: Optional[SmoothingFilter],
                start: float, goal: float, start_time: float) -> ShapedMotion:
        reference = planner.plan((start, 0.0, 0.0), goal, start_time)
        return ShapedMotion(reference, planner, self.output_limits, smoothing, self._shaper,
                            start_time=start_time)

    def _plan_smoothed(self, start: float, goal: float, start_time: float) -> ShapedMotion:
        """Smallest m (jerk_limited), or fastest (m, reference acceleration) (damped_jerk)."""
        mode, limits = self.modes[0], self.limits
        damped = self.profile == 'damped_jerk'
        best: Optional[Tuple[float, float, SmoothingFilter]] = None  # duration, acceleration
        # |jerk| <= 2 k A / Tj always, so this many periods always suffice at full acceleration.
        probe = SmoothingFilter.for_mode(mode, 1, damped)
        enough = (2.0 * probe.jerk_factor * limits.max_acceleration
                  / (probe.length * limits.max_jerk))
        fixed = self.periods is not None
        choices = [self.periods] if fixed else range(1, max(1, math.ceil(enough)) + 2)
        for periods in choices:
            smoothing = SmoothingFilter.for_mode(mode, periods, damped)
            if best is not None and smoothing.length >= best[0]:
                break
            acceleration = limits.max_acceleration
            if damped or fixed:
                acceleration = min(acceleration,
                                   limits.max_jerk * smoothing.length / smoothing.jerk_factor)
            fit = self._fit_acceleration(smoothing, acceleration, start, goal, start_time,
                                         lower=damped or fixed,
                                         beat=None if best is None else best[0])
            if fit is not None and (best is None or fit[0] < best[0]):
                best = fit + (smoothing,)
                # At full acceleration a longer filter only adds its length: stop here.
                if not damped or fit[1] >= limits.max_acceleration:
                    break
        if best is None:
            raise RuntimeError(f'no {self.profile} motion from {start} to {goal} holds the '
                               f'jerk limit')
        _, acceleration, smoothing = best
        return self._motion(self._reference_planner(acceleration), smoothing, start, goal,
                            start_time)

    def _fit_acceleration(self, smoothing: SmoothingFilter, acceleration: float, start: float,
                          goal: float, start_time: float, lower: bool,
                          beat: Optional[float] = None) -> Optional[Tuple[float, float]]:
        """
        Return (duration, acceleration) at `acceleration`, or (if `lower`) the largest lower.

        An acceleration fits when the exact peak jerk of its motion (closed form on the
        trapezoidal reference) holds the limit (phases overlap on short moves). The tries
        need only the reference's breaks and accelerations (_step_jerk_peak): no motion is
        built. None if nothing fits, or if no motion at or below `acceleration` can be
        shorter than `beat` (s; a lower acceleration only makes the reference longer).
        """
        limit = self.limits.max_jerk * (1.0 + LIMIT_TOLERANCE)
        steps = self._steps(smoothing, acceleration, start, goal, start_time)
        if beat is not None and steps[2] >= beat * (1.0 + 1e-12):  # (1e-12: beyond rounding)
            return None  # (known from the reference alone: no peak to evaluate)
        jerk, duration = self._peak(smoothing, steps)
        rejected = None
        for attempt in range(40):
            if attempt:
                jerk, duration = self._step_jerk_peak(smoothing, acceleration, start, goal,
                                                      start_time)
            if jerk <= limit:
                break
            if not lower or not math.isfinite(jerk):
                return None
            rejected = acceleration, jerk - limit
            acceleration *= min(0.95, self.limits.max_jerk / jerk)
        else:
            return None
        if rejected is not None:
            # The steps above undershoot the largest acceleration that fits: close the
            # bracket [fits, breaks the limit] on the excess jerk, by regula falsi with the
            # Illinois modification (both ends move), to 1e-4 of the acceleration.
            (low, low_excess), (high, high_excess) = (acceleration, jerk - limit), rejected
            side = 0
            while high - low > 1e-4 * high:
                middle = (low * high_excess - high * low_excess) / (high_excess - low_excess)
                inset = 0.01 * (high - low)  # strictly inside, so the bracket always shrinks
                middle = min(max(middle, low + inset), high - inset)
                jerk, length = self._step_jerk_peak(smoothing, middle, start, goal, start_time)
                excess = jerk - limit
                if excess <= 0.0:
                    low, low_excess, acceleration, duration = middle, excess, middle, length
                    if side < 0:
                        high_excess *= 0.5
                    side = -1
                else:
                    high, high_excess = middle, excess
                    if side > 0:
                        low_excess *= 0.5
                    side = 1
        return duration, acceleration

    def _step_jerk_peak(self, smoothing: SmoothingFilter, acceleration: float, start: float,
                        goal: float, start_time: float) -> Tuple[float, float]:
        """
        Return the exact peak jerk and the duration of the motion at `acceleration`.

        The same as the motion's smoothed_step_jerk_peak() and duration, without building
        it (see _steps).
        """
        return self._peak(smoothing, self._steps(smoothing, acceleration, start, goal,
                                                 start_time))

    def _steps(self, smoothing: SmoothingFilter, acceleration: float, start: float,
               goal: float, start_time: float
               ) -> Tuple[List[float], List[float], float]:
        """
        Return the reference's breaks, its accelerations and the motion's duration (s).

        Those its ReferencePlanner computes at `acceleration` (the smoothed profiles'
        references have no jerk limit: trapezoid_pieces' closed form); the duration adds the
        span of the filters as ShapedMotion does. No breaks at rest (no acceleration step).
        """
        pieces = trapezoid_pieces(start, goal, self.limits.max_velocity, acceleration,
                                  start_time)
        span = smoothing.length + self._shaper.duration
        if pieces is None:
            rest = PiecewiseReference.at_rest(goal, start_time)
            return [], [], rest.end_time + span - start_time
        breaks, rows = pieces
        return breaks, [2.0 * row[2] for row in rows], breaks[-1] + span - start_time

    def _peak(self, smoothing: SmoothingFilter, steps: Tuple[List[float], List[float], float]
              ) -> Tuple[float, float]:
        """Return the exact peak jerk and the duration of the motion of `steps` (_steps)."""
        breaks, accelerations, duration = steps
        if not breaks:
            return 0.0, duration
        return step_jerk_peak(breaks, accelerations, smoothing, self._shaper), duration


def plan(method: str, start: float, goal: float, limits: JointLimits, modes: Sequence[Mode],
         start_time: float = 0.0) -> ShapedMotion:
    """Plan one rest-to-rest move with `method` ('profile' or 'profile+shaper')."""
    return MotionPlanner.from_method(method, limits, modes).plan(start, goal, start_time)
