"""
`auto` on a joint whose modes follow a schedule: the smallest predicted worst settle time.

Candidates: today's AutoPlanner (core/auto.py) given the modes at the goal pose (what a fixed
configuration tuned where the joint stops would do), and the scheduled methods of
scheduled_planning.py in CANDIDATES (edge-wise shaping on the plant, robust EI per phase and
over the swept range, the dissociated jerk-limited and damped-jerk profiles, the end pose's
ZVD). Each motion is simulated on the time-varying plant (core/scheduled_axis.py) for every
frequency factor of the uncertainty band (the schedule's factors times 1 - u .. 1 + u), and the
candidate with the smallest worst settle time wins (ties: the shorter move). Candidates are
visited in order of duration and dropped once their duration reaches the best worst case found
so far. Every candidate holds every limit, so the winner does too.

Another scheduling joint is followed until `scheduling_end` (s; the motion rests at its goal
meanwhile, scheduled_axis.Held), then taken to rest (the plant then stays at the final pose's
frequencies).
"""
from __future__ import annotations

from collections import OrderedDict
import copy
from dataclasses import dataclass
import math
import time as _time
from typing import Dict, List, Optional, Sequence, Tuple

from .auto import AutoPlanner, band_factors
from .limits import JointLimits, Mode
from .metrics import settle_time
from .schedule import FrequencySchedule
from .scheduled_axis import Held, ScheduledAxis
from .scheduled_planning import FollowedMotion, ScheduledPlanner, Scheduling
from .shaped_motion import ShapedMotion

CANDIDATES = ('ruckig+zv@edges', 'ruckig+zvd@edges', 'ruckig+ei@phases',
              'ruckig+2hump_ei@range', 'ruckig+zvd@end', 'jerk_limited@phases',
              'damped_jerk@phases')
"""Scheduled methods auto tries besides today's auto at the goal pose."""

UNBOUNDED_CANDIDATES = ('trapezoid+zv@edges',)
"""Tried too when the joint has no jerk limit."""

TODAY = 'auto@end'
"""Label of today's AutoPlanner given the modes at the goal pose."""

_REMEMBERED = 32
# today's planners kept (one per goal modes: a long-lived planner whose own position schedules
# its modes meets new ones at every goal)
_TODAY_KEPT = 16


@dataclass(frozen=True)
class ScheduledChoice:
    """One plan: the motion, the winner's label, every candidate's worst settle (s), cost."""

    motion: ShapedMotion
    label: str
    worst: float
    settles: Dict[str, float]
    elapsed_s: float

    def describe(self) -> str:
        """One line: the winner, its worst settle time and the runner-up."""
        others = sorted((worst, label) for label, worst in self.settles.items()
                        if label != self.label and math.isfinite(worst))
        text = f'auto: {self.label} (worst settle {self.worst:.3f} s'
        if others:
            text += f', next best {others[0][1]} {others[0][0]:.3f} s'
        return text + f'; {len(self.settles)} candidates, {self.elapsed_s * 1e3:.0f} ms)'


class ScheduledAutoPlanner:
    """
    auto for scheduled modes (module docstring); plan/hold/describe like AutoPlanner.

    `tolerance` the settle tolerance (joint unit), `uncertainty` the relative error of every
    frequency of the schedule, `scheduling` another joint's rows (p, v, a) at absolute times,
    `optimal` whether today's AutoPlanner also tries its optimal (not filter-based) candidates.
    """

    method = 'auto'

    def __init__(self, limits: JointLimits, modes: Sequence[Mode], schedule: FrequencySchedule,
                 tolerance: float = 1e-4, uncertainty: float = 0.0,
                 scheduling: Optional[Scheduling] = None,
                 scheduling_end: float = -math.inf, optimal: bool = True) -> None:
        """Check the arguments and build the band's plants."""
        self.limits, self.modes, self.schedule = limits, tuple(modes), schedule
        self.optimal = bool(optimal)
        self.tolerance, self.uncertainty = float(tolerance), float(uncertainty)
        self.scheduling, self.scheduling_end = scheduling, float(scheduling_end)
        schedule.check(self.modes)
        if not (math.isfinite(self.tolerance) and self.tolerance > 0.0):
            raise ValueError(f'tolerance must be finite and > 0, got {tolerance!r}')
        if not 0.0 <= self.uncertainty < 0.5:
            raise ValueError(f'uncertainty must satisfy 0 <= u < 0.5, got {uncertainty!r}')
        self.factors = band_factors(self.uncertainty)
        self.plants = tuple(ScheduledAxis(tuple(Mode(m.frequency_hz * f, m.damping)
                                                for m in self.modes), schedule)
                            for f in self.factors)
        names = CANDIDATES + (UNBOUNDED_CANDIDATES if math.isinf(limits.max_jerk) else ())
        self.planners = tuple(ScheduledPlanner(name, limits, self.modes, schedule, scheduling)
                              for name in names)
        self._today: 'OrderedDict[Tuple[Mode, ...], AutoPlanner]' = OrderedDict()
        self._remembered: List[Tuple[ShapedMotion, ScheduledChoice]] = []

    def hold(self, position: float, time: float) -> ShapedMotion:
        """Return a motion resting at `position` from `time` on."""
        return self.planners[0].hold(position, time)

    @property
    def scheduling_joint(self) -> Optional[str]:
        """Return the scheduling joint while its motion is not given (following), or None."""
        return self.schedule.joint if self.scheduling is None else None

    def following(self, motion: ShapedMotion) -> 'ScheduledAutoPlanner':
        """
        Return a copy scheduled by `motion` (another joint's), followed until its end.

        The copy shares today's planners (their designs) with this one.
        """
        scheduling = FollowedMotion(motion)
        result = copy.copy(self)
        result.scheduling, result.scheduling_end = scheduling, float(motion.end_time)
        result.planners = tuple(planner.following(motion) for planner in self.planners)
        result._remembered = []
        return result

    def plan(self, start: float, goal: float, start_time: float = 0.0) -> ShapedMotion:
        """Plan the best rest-to-rest motion from `start` to `goal` from `start_time` (s)."""
        return self.choose(start, goal, start_time).motion

    def describe(self, motion: Optional[ShapedMotion] = None) -> str:
        """One line: the planner, or for a motion it planned why that candidate won."""
        for planned, choice in self._remembered:
            if planned is motion:
                return choice.describe()
        band = f'+-{100.0 * self.uncertainty:.3g} %' if self.uncertainty else 'exact model'
        return (f'auto (tolerance {self.tolerance:.3g}, {band}, {self.schedule.describe()}, '
                f'{len(self.planners) + 1} candidates)')

    def today(self, goal_modes: Sequence[Mode]) -> AutoPlanner:
        """Today's AutoPlanner for `goal_modes` (kept per modes: its designs cost)."""
        key = tuple(goal_modes)
        if key in self._today:
            self._today.move_to_end(key)
        else:
            self._today[key] = AutoPlanner(self.limits, key, self.tolerance, self.uncertainty,
                                           optimal=self.optimal)
            if len(self._today) > _TODAY_KEPT:
                self._today.popitem(last=False)
        return self._today[key]

    def worst_settle(self, motion: ShapedMotion, beat: float = math.inf) -> float:
        """Worst settle time (s) of `motion` over the band's plants (inf once >= `beat`)."""
        if self.scheduling is None:
            final = float(motion.goal)
        else:
            held = Held(motion, self.scheduling_end)
            final = float(self.scheduling([held.end_time])[0][0])
            motion = held
        worst = 0.0
        for plant in self.plants:
            worst = max(worst, settle_time(plant.along(final, self.scheduling), motion,
                                           self.tolerance))
            if worst >= beat:
                return math.inf
        return worst

    def choose(self, start: float, goal: float, start_time: float = 0.0) -> ScheduledChoice:
        """Plan every candidate and keep the smallest worst settle time."""
        began = _time.perf_counter()
        end = self.planners[0].move_range(start, goal, start_time, 'end')[0]
        today = self.today(self.schedule.modes_at(self.modes, end)).plan(start, goal,
                                                                         start_time)
        motions = [(TODAY, today)] + [(p.method, p.plan(start, goal, start_time))
                                      for p in self.planners]
        motions.sort(key=lambda item: item[1].duration)
        settles: Dict[str, float] = {}
        best: Optional[Tuple[float, float, str, ShapedMotion]] = None
        for label, motion in motions:
            beat = math.inf if best is None else best[0]
            if motion.duration >= beat:
                settles[label] = math.inf
                continue
            worst = self.worst_settle(motion, beat)
            settles[label] = worst
            if best is None or (worst, motion.duration) < best[:2]:
                best = (worst, motion.duration, label, motion)
        choice = ScheduledChoice(best[3], best[2], best[0], settles,
                                 _time.perf_counter() - began)
        self._remembered = (self._remembered + [(choice.motion, choice)])[-_REMEMBERED:]
        return choice
