"""
`vibration-shaping scheduling-benchmark`: modes that change with the pose.

Cases: config/scheduled_cases.yaml (cranes, gantries, arms scheduled by their own position or
by the elbow, fast axes). For each case (one move of one joint whose mode follows a schedule,
core/schedule.py) and method: the settle ratio (settle time on the time-varying plant,
core/scheduled_axis.py, over the duration of ruckig's move with the same limits) and whether
the motion holds every limit on a dense sample (metrics.limits_ok, jerk included). Methods
(core/scheduled_planning.py, core/scheduled_auto.py):

- `ruckig`; ZVD and EI tuned to the start, middle and end frequency (`ruckig+zvd@start`, ...)
  and the 2-hump EI sized for the range swept (`ruckig+2hump_ei@range`): the fixed ones;
- the dissociated jerk-limited and damped-jerk profiles `jerk_limited@phases`,
  `damped_jerk@phases`, the robust EI per phase `ruckig+ei@phases`, and edge-wise shaping
  `ruckig+zv@edges`, `ruckig+zvd@edges`;
- `today_auto`: today's AutoPlanner given the modes at the goal pose;
- `auto`: ScheduledAutoPlanner, which includes today's auto among its candidates.

Summaries are geometric means by the size of the frequency change over the positions swept
(max f / min f - 1): under 5 %, 5 to 20 %, 20 % or more, and over all cases. Targets: for
changes of 20 % or more auto's mean ratio at least TARGET_GAIN times better (smaller) than the
best fixed method's; under 5 % auto no worse than today's auto; every limit held by every
method in every case.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, TextIO, Tuple

from .arguments import names
from .benchmark import geometric_mean, read_case_file
from .executables import config_path
from .tables import text_table
from ..core.auto import AutoPlanner
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.metrics import limits_ok, settle_time
from ..core.schedule import FrequencySchedule
from ..core.scheduled_auto import ScheduledAutoPlanner
from ..core.scheduled_axis import Held, ScheduledAxis
from ..core.scheduled_planning import ScheduledPlanner
from ..core.shaped_motion import ShapedMotion

CASES_FILE = 'scheduled_cases.yaml'
"""Default case list (config/ of the source tree, else of the installed share)."""

FIXED_METHODS = ('ruckig+zvd@start', 'ruckig+zvd@mid', 'ruckig+zvd@end', 'ruckig+ei@start',
                 'ruckig+ei@mid', 'ruckig+ei@end', 'ruckig+2hump_ei@range')
"""Methods tuned to one frequency (or one band) for the whole move."""

DEFAULT_METHODS = ('ruckig',) + FIXED_METHODS + (
    'jerk_limited@phases', 'damped_jerk@phases', 'ruckig+ei@phases', 'ruckig+zv@edges',
    'ruckig+zvd@edges', 'today_auto', 'auto')
"""Methods run when none are given."""

GROUPS = (('under 5 %', 0.0, 0.05), ('5 to 20 %', 0.05, 0.2), ('20 % or more', 0.2, math.inf))
"""Frequency-change groups of the summary: (title, lowest, highest) change."""

TARGET_GAIN = 2.0
"""For changes of 20 % or more, auto's mean ratio times this must not exceed the best fixed."""


@dataclass(frozen=True)
class ScheduledCase:
    """One move of one joint with one scheduled mode; `scheduling` another joint's move."""

    name: str
    start: float
    goal: float
    limits: JointLimits
    mode: Mode
    schedule: FrequencySchedule
    tolerance: float
    scheduling: Optional[ShapedMotion] = None

    @classmethod
    def from_dict(cls, entry: Dict[str, object], tolerance: float) -> 'ScheduledCase':
        """Build a case from one entry of the case file (see its header); ValueError if bad."""
        try:
            other = entry.get('scheduling')
            scheduling = None
            if other is not None:
                limits = JointLimits(float(other['max_velocity']),
                                     float(other['max_acceleration']),
                                     float(other['max_jerk']))
                scheduling = MotionPlanner('ruckig', limits).plan(float(other['start']),
                                                                  float(other['goal']), 0.0)
            return cls(str(entry['name']), float(entry['start']), float(entry['goal']),
                       JointLimits(float(entry['max_velocity']),
                                   float(entry['max_acceleration']), float(entry['max_jerk'])),
                       Mode(float(entry['frequency_hz']), float(entry['damping'])),
                       FrequencySchedule(entry['positions'], entry['scale'],
                                         joint=None if other is None else 'other'),
                       float(entry.get('tolerance', tolerance)), scheduling)
        except (KeyError, TypeError) as error:
            raise ValueError(f'case {entry.get("name", entry)!r}: {error!r}') from None

    def trajectory(self, times) -> object:
        """Return the scheduling joint's rows (p, v, a) at `times` (cases with one)."""
        return self.scheduling.evaluate(times)[:3]

    @property
    def swept(self) -> Tuple[float, float]:
        """Scheduling positions (low, high) the move sweeps."""
        if self.scheduling is None:
            return min(self.start, self.goal), max(self.start, self.goal)
        ends = (self.scheduling.start_position, self.scheduling.goal)
        return min(ends), max(ends)

    @property
    def change(self) -> float:
        """Frequency change over the positions swept: max f / min f - 1."""
        low, high = self.schedule.factor_range(*self.swept)
        return float(high[0] / low[0] - 1.0)


def load_cases(path: Optional[str] = None) -> Tuple[List[ScheduledCase], str]:
    """Read the case list (default config/scheduled_cases.yaml); ValueError if bad."""
    from pathlib import Path
    source = Path(path) if path else config_path(CASES_FILE)
    data = read_case_file(source)
    tolerance = float(data.get('tolerance', 1e-4))
    cases = [ScheduledCase.from_dict(entry, tolerance) for entry in data['cases']]
    if not cases:
        raise ValueError(f'{source}: no cases')
    return cases, str(source)


def _planner(method: str, case: ScheduledCase):
    """Return the planner of `method` on `case` (see the module docstring)."""
    scheduling = None if case.scheduling is None else case.trajectory
    if method == 'auto':
        end = -math.inf if case.scheduling is None else case.scheduling.end_time
        return ScheduledAutoPlanner(case.limits, (case.mode,), case.schedule, case.tolerance,
                                    scheduling=scheduling, scheduling_end=end)
    if method == 'today_auto':
        at_end = ScheduledPlanner('ruckig', case.limits, (case.mode,), case.schedule,
                                  scheduling).move_range(case.start, case.goal, 0.0, 'end')[0]
        return AutoPlanner(case.limits, case.schedule.modes_at((case.mode,), at_end),
                           case.tolerance)
    return ScheduledPlanner(method, case.limits, (case.mode,), case.schedule, scheduling)


def run_case(case: ScheduledCase, methods: Sequence[str]) -> Dict[str, object]:
    """Settle ratio, limits and plan time of every method on one case."""
    plant = ScheduledAxis((case.mode,), case.schedule)
    reference = MotionPlanner('ruckig', case.limits).plan(case.start, case.goal, 0.0).duration
    rows = {}
    for method in methods:
        planner = _planner(method, case)
        began = time.perf_counter()
        motion = planner.plan(case.start, case.goal, 0.0)
        elapsed = time.perf_counter() - began
        simulated, final = motion, case.goal
        if case.scheduling is not None:
            simulated = Held(motion, case.scheduling.end_time)
            final = case.scheduling.goal
        along = plant.along(final, None if case.scheduling is None else case.trajectory)
        settle = settle_time(along, simulated, case.tolerance)
        rows[method] = {'ratio': settle / reference, 'settle_s': settle,
                        'duration_s': motion.duration,
                        'limits_ok': bool(limits_ok(motion, case.limits).ok),
                        'plan_s': elapsed, 'description': planner.describe(motion)}
    return {'name': case.name, 'frequency_hz': case.mode.frequency_hz,
            'damping': case.mode.damping, 'change': case.change,
            'scheduled_by': 'own' if case.scheduling is None else 'other',
            'ruckig_duration_s': reference, 'methods': rows}


def summarize(results: Sequence[Dict[str, object]],
              methods: Sequence[str]) -> Dict[str, Dict[str, object]]:
    """Geometric-mean ratios per method, per change group and over all cases; the targets."""
    groups = {title: [r for r in results if low <= r['change'] < high]
              for title, low, high in GROUPS}
    groups['all'] = list(results)
    summary: Dict[str, Dict[str, object]] = {}
    for title, members in groups.items():
        summary[title] = {'cases': len(members), 'ratios': {
            method: geometric_mean([r['methods'][method]['ratio'] for r in members])
            if members else math.nan for method in methods}}
    summary['targets'] = _targets(summary, results, methods)
    return summary


def _targets(summary: Dict[str, Dict[str, object]], results: Sequence[Dict[str, object]],
             methods: Sequence[str]) -> Dict[str, object]:
    """Each target: met, and the figures it compares."""
    targets: Dict[str, object] = {}
    large = summary['20 % or more']
    fixed = [m for m in FIXED_METHODS if m in methods]
    if 'auto' in methods and fixed and large['cases']:
        best = min(fixed, key=lambda m: large['ratios'][m])
        targets['large'] = {'met': bool(TARGET_GAIN * large['ratios']['auto']
                                        <= large['ratios'][best]),
                            'auto': large['ratios']['auto'], 'best_fixed': best,
                            'best_fixed_ratio': large['ratios'][best],
                            'gain': large['ratios'][best] / large['ratios']['auto']}
    small = summary['under 5 %']
    if 'auto' in methods and 'today_auto' in methods and small['cases']:
        targets['small'] = {'met': bool(small['ratios']['auto']
                                        <= small['ratios']['today_auto'] * (1.0 + 1e-9)),
                            'auto': small['ratios']['auto'],
                            'today_auto': small['ratios']['today_auto']}
    broken = [(r['name'], m) for r in results for m in methods
              if not r['methods'][m]['limits_ok']]
    targets['limits'] = {'met': not broken, 'broken': broken}
    return targets


def run(cases: Sequence[ScheduledCase], methods: Sequence[str] = DEFAULT_METHODS,
        log: Callable[[str], None] = lambda text: None) -> Dict[str, object]:
    """Run every case; return the report (cases, summary with the targets, run time)."""
    began = time.perf_counter()
    results = []
    for case in cases:
        log(f'{case.name} ({100.0 * case.change:.0f} % change)')
        results.append(run_case(case, methods))
    return {'cases': results, 'methods': list(methods),
            'summary': summarize(results, methods), 'elapsed_s': time.perf_counter() - began}


def format_report(report: Dict[str, object]) -> str:
    """Return the report as text: ratios per case, means per group, the targets."""
    methods = report['methods']
    out = ['Settle ratio = settle time on the time-varying plant / ruckig move time (same '
           'limits); "!" = a limit is broken; change = max f / min f - 1 over the positions '
           'swept.', '']
    lines = [[c['name'], f'{100.0 * c["change"]:.0f}', c['scheduled_by']]
             + [f'{c["methods"][m]["ratio"]:.2f}' + ('' if c['methods'][m]['limits_ok'] else '!')
                for m in methods]
             for c in report['cases']]
    out += text_table(['case', 'change %', 's by'] + list(methods), lines) + ['']
    if 'auto' in methods:
        out.append('Choices of auto:')
        out += text_table(['case', 'auto'], [[c['name'], c['methods']['auto']['description']]
                                             for c in report['cases']]) + ['']
    summary = report['summary']
    titles = [title for title, _, _ in GROUPS] + ['all']
    out.append('Geometric means of the settle ratio:')
    lines = [[m] + [f'{summary[t]["ratios"][m]:.3f}' for t in titles]
             + [f'{1e3 * _mean([c["methods"][m]["plan_s"] for c in report["cases"]]):.0f}']
             for m in methods]
    out += text_table(['method'] + [f'{t} ({summary[t]["cases"]})' for t in titles]
                      + ['plan ms'], lines) + ['']
    targets = summary['targets']
    if 'large' in targets:
        large = targets['large']
        out.append(f'Target, changes of 20 % or more: auto {large["auto"]:.3f} x '
                   f'{TARGET_GAIN:g} <= best fixed {large["best_fixed"]} '
                   f'{large["best_fixed_ratio"]:.3f} (gain {large["gain"]:.2f}): '
                   + ('met' if large['met'] else 'MISSED'))
    if 'small' in targets:
        small = targets['small']
        out.append(f'Target, changes under 5 %: auto {small["auto"]:.3f} <= today\'s auto '
                   f'{small["today_auto"]:.3f}: ' + ('met' if small['met'] else 'MISSED'))
    limits = targets['limits']
    out.append('Target, every limit held by every method: ' + (
        'met' if limits['met'] else 'MISSED (' + ', '.join(
            f'{name} {method}' for name, method in limits['broken']) + ')'))
    out.append(f'Run time {report["elapsed_s"]:.1f} s.')
    return '\n'.join(out) + '\n'


def _mean(values: Sequence[float]) -> float:
    """Arithmetic mean."""
    return sum(values) / len(values)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping scheduling-benchmark`."""
    parser.add_argument('--json', action='store_true', help='the full report as JSON')
    parser.add_argument('--cases', metavar='FILE',
                        help='case list (YAML, or .json; default config/scheduled_cases.yaml)')
    parser.add_argument('--methods', help='comma-separated methods (default: all)')
    parser.add_argument('--limit', type=int, help='run only the first N cases')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Run the benchmark and print its report (or JSON); progress on stderr."""
    cases, _ = load_cases(args.cases)
    if args.limit is not None:
        cases = cases[:max(0, args.limit)]
    methods = names(args.methods) or list(DEFAULT_METHODS)
    report = run(cases, methods,
                 log=lambda text: sys.stderr.write(f'scheduling-benchmark: {text}\n'))
    if args.json:
        json.dump(report, out, indent=1, default=lambda value: None)
        out.write('\n')
    else:
        out.write(format_report(report))
