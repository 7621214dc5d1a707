"""
Settle-time benchmark: every method on a fixed set of one-mode moves (config/benchmark_cases).

For each case and method: the settle ratio (settle time / duration of ruckig's move with the
same limits) on the exact model, the same with the plant's frequency u above and u below the
model (worst of the two), and whether the motion honours the joint's real limits on a dense
sample (metrics.limits_ok, jerk included: trapezoid and cubic have unbounded jerk). Summaries
are geometric means over the cases. `auto` (and `auto_shaped`, auto without its time-optimal
candidate) is planned with uncertainty 0 for the exact-model column and with the case file's
uncertainty for the robustness column.

Each case also reports ruckig's closed-form undamped residual (THEORY.md section 5),
R = D |sinc(f D/v) sinc(f v/a) sinc(f a/j)|, as R / tolerance and as the ratio of the sinc
product to its envelope prod min(1, 1/(pi x)): a ratio near 0 means ruckig cancels the mode by
accident, which the case list avoids (ACCIDENT_RATIO).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
import time
from typing import Callable, Dict, Optional, Sequence, TextIO, Tuple

import numpy as np

from .arguments import names, UsageError
from .executables import config_path
from .tables import text_table
from ..core.auto import AutoPlanner
from ..core.flexible_axis import FlexibleAxis
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner, parse_method
from ..core.metrics import limits_ok, settle_time

DEFAULT_METHODS = ('ruckig', 'ruckig+zv', 'ruckig+mzv', 'ruckig+zvd', 'ruckig+ei',
                   'ruckig+2hump_ei', 'quintic+zvd', 'jerk_limited', 'damped_jerk',
                   'trapezoid+zv', 'auto_shaped', 'auto')
"""
Methods run when none are given.

'auto' is AutoPlanner; 'auto_shaped' is AutoPlanner without the time-optimal candidate (every
motion then cancels the modes with its filter chain, as replanning needs).
"""

ACCIDENT_RATIO = 0.2
"""Smallest sinc-product-to-envelope ratio of ruckig's residual a case may have."""

MIN_RESIDUAL = 10.0
"""Smallest ruckig residual R, in tolerances, a case may have."""

CASES_FILE = 'benchmark_cases.yaml'
"""Name of the default case list (config/ of the source tree or the installed share)."""


@dataclass(frozen=True)
class Case:
    """One rest-to-rest move of `distance` (joint unit) with one mode and a settle tolerance."""

    name: str
    distance: float
    limits: JointLimits
    mode: Mode
    tolerance: float

    @classmethod
    def from_dict(cls, entry: Dict[str, object], tolerance: float) -> 'Case':
        """Build from one case-file entry; raise ValueError for missing or bad fields."""
        try:
            limits = JointLimits(entry['max_velocity'], entry['max_acceleration'],
                                 entry.get('max_jerk', math.inf))
            mode = Mode(entry['frequency_hz'], entry.get('damping', 0.0))
            distance = float(entry['distance'])
            tolerance = float(entry.get('tolerance', tolerance))
            name = str(entry.get('name', f'{mode.frequency_hz:g} Hz'))
        except KeyError as error:
            raise ValueError(f'benchmark case {entry!r} lacks {error}') from None
        if not (math.isfinite(distance) and distance != 0.0):
            raise ValueError(f'case {name}: distance must be finite and non-zero')
        if not (math.isfinite(tolerance) and tolerance > 0.0):
            raise ValueError(f'case {name}: tolerance must be finite and > 0')
        return cls(name, distance, limits, mode, tolerance)


@dataclass(frozen=True)
class CaseList:
    """The cases, the robustness uncertainty u (fraction) and where they came from."""

    cases: Tuple[Case, ...]
    uncertainty: float
    source: str


def default_cases_path() -> Path:
    """Return the case list of the source tree, else of the installed package's share."""
    return config_path(CASES_FILE)


def read_case_file(path: Path) -> Dict[str, object]:
    """Read a case file (YAML, or JSON for '.json') with a list of `cases`; ValueError if bad."""
    try:
        text = path.read_text()
    except OSError as error:
        raise ValueError(f'cannot read the case list {path}: {error.strerror}') from None
    if path.suffix == '.json':
        try:
            data = json.loads(text)
        except ValueError as error:
            raise ValueError(f'{path}: {error}') from None
    else:
        try:
            import yaml
        except ImportError:
            raise ValueError(f'reading {path} needs PyYAML (python3-yaml); or give a .json '
                             'list') from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f'{path}: {" ".join(str(error).split())}') from None
    if not isinstance(data, dict) or not isinstance(data.get('cases'), list):
        raise ValueError(f'{path}: expected a mapping with a list of cases')
    return data


def load_cases(path: Optional[str] = None) -> CaseList:
    """Read a case list (YAML, or JSON for a '.json' file); ValueError if unreadable or bad."""
    path = Path(path) if path else default_cases_path()
    data = read_case_file(path)
    tolerance = float(data.get('tolerance', 1e-4))
    uncertainty = float(data.get('uncertainty', 0.1))
    if not 0.0 <= uncertainty < 0.5:
        raise ValueError(f'{path}: uncertainty must satisfy 0 <= u < 0.5')
    cases = tuple(Case.from_dict(entry, tolerance) for entry in data['cases'])
    if not cases:
        raise ValueError(f'{path}: no cases')
    return CaseList(cases, uncertainty, str(path))


def ruckig_residual(case: Case) -> Tuple[float, float]:
    """
    Return ruckig's undamped residual R (joint unit) and its sinc-to-envelope ratio.

    R = D |sinc(f D/v) sinc(f v/a) sinc(f a/j)| with v, a the peaks ruckig reaches.
    """
    motion = MotionPlanner('ruckig', case.limits).plan(0.0, case.distance)
    velocity, acceleration = motion.peaks()[:2]
    widths = (abs(case.distance) / velocity, velocity / acceleration,
              acceleration / case.limits.max_jerk)
    x = case.mode.frequency_hz * np.array(widths)
    product = float(np.prod(np.abs(np.sinc(x))))
    envelope = float(np.prod(np.minimum(1.0, 1.0 / (math.pi * np.maximum(x, 1e-300)))))
    return abs(case.distance) * product, product / envelope


def _planner(method: str, case: Case, uncertainty: float):
    if method in ('auto', 'auto_shaped'):
        return AutoPlanner(case.limits, (case.mode,), case.tolerance, uncertainty,
                           optimal=method == 'auto').prepare()
    return MotionPlanner.from_method(method, case.limits, (case.mode,))


def run_case(case: Case, methods: Sequence[str], uncertainty: float) -> Dict[str, object]:
    """All figures of one case (see the module docstring); ratios are plain floats."""
    baseline = MotionPlanner('ruckig', case.limits).plan(0.0, case.distance).duration
    residual, ratio = ruckig_residual(case)
    plants = {factor: FlexibleAxis.from_modes([case.mode.scaled(factor)])
              for factor in (1.0, 1.0 - uncertainty, 1.0 + uncertainty)}
    rows = {}
    for method in methods:
        exact_planner, setup_s = _timed(_planner, method, case, 0.0)
        exact_motion, plan_s = _timed(exact_planner.plan, 0.0, case.distance)
        robust_planner, robust_motion, robust_plan_s = exact_planner, exact_motion, plan_s
        if method in ('auto', 'auto_shaped') and uncertainty > 0.0:
            robust_planner, robust_setup_s = _timed(_planner, method, case, uncertainty)
            setup_s = max(setup_s, robust_setup_s)
            robust_motion, robust_plan_s = _timed(robust_planner.plan, 0.0, case.distance)
        exact = settle_time(plants[1.0], exact_motion, case.tolerance)
        robust = max(settle_time(plants[factor], robust_motion, case.tolerance)
                     for factor in (1.0 - uncertainty, 1.0 + uncertainty))
        ok = bool(limits_ok(exact_motion, case.limits)
                  and (robust_motion is exact_motion or limits_ok(robust_motion, case.limits)))
        rows[method] = {'duration_s': exact_motion.duration, 'settle_s': exact,
                        'robust_settle_s': robust, 'ratio': exact / baseline,
                        'robust_ratio': robust / baseline, 'limits_ok': ok, 'plan_s': plan_s,
                        'robust_plan_s': robust_plan_s, 'setup_s': setup_s,
                        'description': exact_planner.describe(exact_motion),
                        'robust_description': robust_planner.describe(robust_motion)}
    return {'name': case.name, 'distance': case.distance,
            'limits': list(case.limits.as_tuple()), 'frequency_hz': case.mode.frequency_hz,
            'damping': case.mode.damping, 'tolerance': case.tolerance,
            'ruckig_duration_s': baseline, 'ruckig_residual': residual,
            'ruckig_residual_tolerances': residual / case.tolerance,
            'ruckig_sinc_ratio': ratio, 'methods': rows}


def _timed(function: Callable, *args: object) -> Tuple[object, float]:
    began = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - began


def geometric_mean(values: Sequence[float]) -> float:
    """Geometric mean of positive numbers (inf if one is inf)."""
    values = np.asarray(values, dtype=float)
    if np.any(np.isinf(values)):
        return math.inf
    return float(np.exp(np.mean(np.log(values))))


def run(case_list: CaseList, methods: Sequence[str] = DEFAULT_METHODS,
        limit: Optional[int] = None,
        log: Optional[Callable[[str], None]] = None) -> Dict[str, object]:
    """Run the benchmark; returns a JSON-ready report with per-case rows and the summary."""
    began = time.perf_counter()
    cases = case_list.cases[:limit] if limit else case_list.cases
    results = []
    for index, case in enumerate(cases):
        results.append(run_case(case, methods, case_list.uncertainty))
        if log is not None:
            log(f'{index + 1}/{len(cases)} {case.name} done '
                f'({time.perf_counter() - began:.1f} s)')
    summary = {}
    for method in methods:
        rows = [result['methods'][method] for result in results]
        summary[method] = {
            'ratio': geometric_mean([row['ratio'] for row in rows]),
            'robust_ratio': geometric_mean([row['robust_ratio'] for row in rows]),
            'limits_ok': all(row['limits_ok'] for row in rows),
            'plan_s_mean': float(np.mean([row['plan_s'] for row in rows])),
            'robust_plan_s_mean': float(np.mean([row['robust_plan_s'] for row in rows])),
            'plan_s_max': float(max(max(row['plan_s'], row['robust_plan_s']) for row in rows)),
            'setup_s_mean': float(np.mean([row['setup_s'] for row in rows]))}
    return {'source': case_list.source, 'uncertainty': case_list.uncertainty,
            'cases': results, 'summary': summary,
            'elapsed_s': time.perf_counter() - began}


def _choice(description: str) -> str:
    """Return the winner's name in an auto description ('auto: NAME (worst settle ...')."""
    return description.split(': ', 1)[-1].split(' (worst settle')[0]


def format_report(report: Dict[str, object]) -> str:
    """Format the report as text: the cases, the ratio tables, then the geometric means."""
    methods = list(report['summary'])
    pct = 100.0 * report['uncertainty']
    out = [f'Settle ratio = settle time / ruckig move time (same limits); '
           f'"+-{pct:g} %" = worst of the plant at {1 - report["uncertainty"]:g} and '
           f'{1 + report["uncertainty"]:g} x the model frequency; "!" = a limit is broken.',
           '']
    header = ['case', 'f Hz', 'zeta', 'D', 'ruckig s', 'R/tol', 'sinc/env']
    lines = [[c['name'], f'{c["frequency_hz"]:g}', f'{c["damping"]:g}', f'{c["distance"]:g}',
              f'{c["ruckig_duration_s"]:.3f}', f'{c["ruckig_residual_tolerances"]:.0f}',
              f'{c["ruckig_sinc_ratio"]:.2f}'] for c in report['cases']]
    out += text_table(header, lines) + ['']
    for key, title in (('ratio', 'exact model'), ('robust_ratio', f'+-{pct:g} % frequency')):
        out.append(f'Settle ratio, {title}:')
        lines = []
        for c in report['cases']:
            line = [c['name']]
            for method in methods:
                row = c['methods'][method]
                line.append(f'{row[key]:.2f}' + ('' if row['limits_ok'] else '!'))
            lines.append(line)
        out += text_table(['case'] + methods, lines) + ['']
    for method in (m for m in methods if m.startswith('auto')):
        out.append(f'Choices of {method} (exact model | +-{pct:g} %):')
        lines = [[c['name'], _choice(c['methods'][method]['description']),
                  _choice(c['methods'][method]['robust_description'])] for c in report['cases']]
        out += text_table(['case', 'exact model', f'+-{pct:g} %'], lines) + ['']
    out.append(f'Geometric means over {len(report["cases"])} cases:')
    lines = [[method, f'{s["ratio"]:.3f}', f'{s["robust_ratio"]:.3f}',
              'yes' if s['limits_ok'] else 'NO', f'{1e3 * s["plan_s_mean"]:.0f}',
              f'{1e3 * s["robust_plan_s_mean"]:.0f}', f'{1e3 * s["plan_s_max"]:.0f}',
              f'{1e3 * s["setup_s_mean"]:.0f}']
             for method, s in report['summary'].items()]
    out += text_table(['method', 'exact', f'+-{pct:g} %', 'limits_ok', 'plan ms',
                       f'plan ms +-{pct:g} %', 'max plan ms', 'setup ms'], lines)
    out.append('(plan: one plan, mean over the cases; setup: building the planner, for auto the '
               'shaper designs)')
    fixed = {m: s for m, s in report['summary'].items()
             if not m.startswith('auto') and s['limits_ok']}
    if fixed:
        out.append('')
        for key, title in (('ratio', 'exact model'), ('robust_ratio', f'+-{pct:g} %')):
            best = min(fixed, key=lambda m: fixed[m][key])
            out.append(f'Best fixed method within the limits, {title}: {best} '
                       f'({fixed[best][key]:.3f})')
    out.append(f'Run time {report["elapsed_s"]:.1f} s.')
    return '\n'.join(out) + '\n'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping benchmark`."""
    parser.add_argument('--json', action='store_true', help='the full report as JSON')
    parser.add_argument('--cases', metavar='FILE',
                        help='case list (YAML, or .json; default config/benchmark_cases.yaml)')
    parser.add_argument('--methods', help='comma-separated methods (default: the usual set '
                                          'and auto)')
    parser.add_argument('--limit', type=int, metavar='N', help='run the first N cases only')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """`benchmark`: settle ratios of every method on the case list, as tables or JSON."""
    methods = names(args.methods) or list(DEFAULT_METHODS)
    for method in methods:
        if method not in ('auto', 'auto_shaped'):
            parse_method(method)
    if args.limit is not None and args.limit < 1:
        raise UsageError(f'--limit must be >= 1, got {args.limit}')
    report = run(load_cases(args.cases), methods, args.limit,
                 log=lambda text: sys.stderr.write(f'benchmark: {text}\n'))
    if args.json:
        json.dump(report, out, indent=1)
        out.write('\n')
    else:
        out.write(format_report(report))
