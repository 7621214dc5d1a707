"""
`vibration-shaping`: plan, compare and study vibration-cancelling moves without ROS.

Subcommands: `plan` (sampled trajectory and summary), `compare` (settle time and residual
vibration of several methods on one move, against a plant that may differ from the model),
`bench` (timings of the core and, with --ros, of the installed trajectory_generator node),
`benchmark` (settle time of every method on a fixed set of cases), `figures` (the paper's
figures as PNG files). `--method auto` picks the motion with the smallest worst-case settle time
for --tolerance and --uncertainty.
Bad arguments print one line on standard error and exit with status 2.
"""
from __future__ import annotations

import argparse
import csv
from dataclasses import replace
import json
import math
import sys
from typing import Dict, List, Optional, Sequence

import numpy as np

from .core.auto import AutoPlanner
from .core.flexible_axis import FlexibleAxis
from .core.limits import JointLimits, Mode
from .core.methods import MotionPlanner, parse_method, PROFILES
from .core.metrics import evaluate_motion

DEFAULT_METHODS = PROFILES + ('ruckig+zv', 'ruckig+zvd', 'ruckig+ei', 'trapezoid+zv', 'auto')
"""Methods `compare` runs when --methods is not given."""


class UsageError(Exception):
    """A bad command line: reported in one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError instead of printing the usage."""

    def error(self, message: str) -> None:  # argparse's hook; one line instead of usage
        raise UsageError(message)


def _mode(text: str) -> Mode:
    try:
        return Mode.parse(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _add_move_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--start', type=float, default=0.0, help='start position (m or rad)')
    parser.add_argument('--goal', type=float, required=True, help='goal position')
    parser.add_argument('--vmax', type=float, required=True, help='max velocity (unit/s)')
    parser.add_argument('--amax', type=float, required=True, help='max acceleration (unit/s^2)')
    parser.add_argument('--jmax', type=float, default=math.inf, help='max jerk (unit/s^3)')
    parser.add_argument('--min-position', type=float, help='lower position bound')
    parser.add_argument('--max-position', type=float, help='upper position bound')
    parser.add_argument('--mode', type=_mode, action='append', default=[], metavar='F:Z',
                        help='design mode, frequency (Hz) and damping ratio; repeatable, the '
                             'first is the one jerk_limited and damped_jerk tune to')


def _limits(args: argparse.Namespace) -> JointLimits:
    return JointLimits(args.vmax, args.amax, args.jmax, args.min_position, args.max_position)


def _add_auto_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--tolerance', type=float, default=1e-4,
                        help='settle tolerance on the deflection (m, default 1e-4)')
    parser.add_argument('--uncertainty', type=float, default=0.0,
                        help='relative error of the mode frequencies auto must withstand '
                             '(0.1 = +-10 %%, default 0)')


def make_planner(method: str, limits: JointLimits, modes: Sequence[Mode],
                 tolerance: float = 1e-4, uncertainty: float = 0.0):
    """Return a MotionPlanner for 'profile[+shaper]', or an AutoPlanner for 'auto'."""
    if method == 'auto':
        return AutoPlanner(limits, modes, tolerance, uncertainty)
    return MotionPlanner.from_method(method, limits, modes)


def _check_tolerance(args: argparse.Namespace) -> None:
    if not (math.isfinite(args.tolerance) and args.tolerance > 0):
        raise UsageError(f'--tolerance must be finite and > 0, got {args.tolerance}')
    if not (math.isfinite(args.uncertainty) and 0.0 <= args.uncertainty < 0.5):
        raise UsageError(f'--uncertainty must satisfy 0 <= u < 0.5, got {args.uncertainty}')


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line parser of `vibration-shaping`."""
    parser = _Parser(prog='vibration-shaping', description=__doc__.strip().splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)

    plan = commands.add_parser('plan', help='sample one move')
    _add_move_options(plan)
    plan.add_argument('--method', default='damped_jerk',
                      help="profile or 'profile+shaper' (default damped_jerk)")
    plan.add_argument('--rate', type=float, default=1000.0, help='sample rate (Hz)')
    _add_auto_options(plan)
    output = plan.add_mutually_exclusive_group()
    output.add_argument('--csv', metavar='FILE', help="write samples as CSV ('-' = stdout)")
    output.add_argument('--json', action='store_true', help='summary and samples as JSON')

    compare = commands.add_parser('compare', help='settle time and residual of methods')
    _add_move_options(compare)
    compare.add_argument('--plant-mode', type=_mode, action='append', default=[],
                         metavar='F:Z', help='true plant mode (default: the design modes)')
    _add_auto_options(compare)
    compare.add_argument('--methods', default=','.join(DEFAULT_METHODS),
                         help='comma-separated methods (default: all)')
    compare.add_argument('--json', action='store_true', help='JSON list instead of a table')

    bench = commands.add_parser('bench', help='benchmarks of the core (and the ROS node)')
    bench.add_argument('--json', action='store_true', help='the figures as JSON')
    bench.add_argument('--quick', action='store_true',
                       help='short runs (a smoke test; --ros streams for 3 s)')
    bench.add_argument('--ros', action='store_true',
                       help='also benchmark the installed trajectory_generator over DDS')
    bench.add_argument('--seconds', type=float, metavar='S',
                       help='length of the --ros moving stream (default 30, --quick 3)')
    bench.add_argument('--goals', type=int, metavar='N',
                       help='goals of the --ros latency benchmark (default 50, --quick 10)')
    bench.add_argument('--method', default=None,
                       help='--ros node profile+shaper (default damped_jerk+zv)')

    benchmark = commands.add_parser('benchmark', help='settle time of every method on the '
                                                      'benchmark cases')
    benchmark.add_argument('--json', action='store_true', help='the full report as JSON')
    benchmark.add_argument('--cases', metavar='FILE',
                           help='case list (YAML, or .json; default config/benchmark_cases.yaml)')
    benchmark.add_argument('--methods', help='comma-separated methods (default: the usual set '
                                             'and auto)')
    benchmark.add_argument('--limit', type=int, metavar='N', help='run the first N cases only')

    figures = commands.add_parser('figures', help="draw the paper's figures as PNG files")
    figures.add_argument('--out', required=True, metavar='DIR', help='output directory')
    figures.add_argument('--only', metavar='NAMES',
                         help='comma-separated figure names (default: all)')
    return parser


def _summary(planner: MotionPlanner, motion, samples: np.ndarray) -> Dict[str, object]:
    velocity, acceleration, jerk, (low, high) = motion.peaks()
    return {'method': planner.method, 'description': planner.describe(motion),
            'duration_s': motion.duration, 'peak_velocity': velocity,
            'peak_acceleration': acceleration, 'peak_jerk': jerk,
            'limits_ok': not _violations(planner.limits, motion),
            'samples': int(samples.shape[1])}


def _violations(limits: JointLimits, motion) -> bool:
    """Return True if the motion breaks the joint's real limits (jerk included)."""
    return bool(replace(motion, limits=limits).limit_violations())


def run_plan(args: argparse.Namespace, out) -> None:
    """`plan`: sample the motion at --rate from its start to its end (inclusive)."""
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f'--rate must be finite and > 0, got {args.rate}')
    _check_tolerance(args)
    planner = make_planner(args.method, _limits(args), args.mode, args.tolerance,
                           args.uncertainty)
    motion = planner.plan(args.start, args.goal, 0.0)
    count = int(math.floor(motion.duration * args.rate + 1e-9)) + 1
    times = np.append(np.arange(count) / args.rate, [motion.end_time])
    times = np.unique(times)
    samples = np.vstack([times, motion.evaluate(times)])
    summary = _summary(planner, motion, samples)
    if args.json:
        summary['columns'] = ['t', 'position', 'velocity', 'acceleration', 'jerk']
        summary['data'] = samples.T.tolist()
        json.dump(summary, out, indent=1)
        out.write('\n')
        return
    if args.csv:
        target = out if args.csv == '-' else open(args.csv, 'w', newline='')
        try:
            writer = csv.writer(target)
            writer.writerow(['t', 'position', 'velocity', 'acceleration', 'jerk'])
            writer.writerows(samples.T.tolist())
        finally:
            if target is not out:
                target.close()
        if args.csv == '-':
            return
    for key, value in summary.items():
        out.write(f'{key:18s} {value:.6g}\n' if isinstance(value, float)
                  else f'{key:18s} {value}\n')


def compare_methods(methods: Sequence[str], start: float, goal: float, limits: JointLimits,
                    modes: Sequence[Mode], plant_modes: Sequence[Mode],
                    tolerance: float, uncertainty: float = 0.0) -> List[Dict[str, object]]:
    """One row per method: the figures of `evaluate_motion` on the plant `plant_modes`."""
    axis = FlexibleAxis.from_modes(plant_modes or modes)
    reference = MotionPlanner('trapezoid', limits, tuple(modes)).plan(start, goal, 0.0)
    rows = []
    for method in methods:
        planner = make_planner(method, limits, modes, tolerance, uncertainty)
        motion = planner.plan(start, goal, 0.0)
        report = evaluate_motion(axis, motion, tolerance, reference, limits)
        rows.append({'method': method, 'description': planner.describe(motion),
                     **vars(report)})
    return rows


def _format_table(rows: Sequence[Dict[str, object]]) -> str:
    columns = [('method', 'method', '{}'), ('duration_s', 'duration s', '{:.4f}'),
               ('settle_time_s', 'settle s', '{:.4f}'), ('residual_m', 'residual m', '{:.3e}'),
               ('residual_pct_E', 'resid E %', '{:.3f}'),
               ('residual_pct_S', 'resid S %', '{:.3f}'),
               ('peak_velocity', 'peak v', '{:.4g}'), ('peak_acceleration', 'peak a', '{:.4g}'),
               ('peak_jerk', 'peak j', '{:.4g}'), ('limits_ok', 'limits', '{}')]
    cells = [[title for _, title, _ in columns]]
    for row in rows:
        cells.append([template.format(row[key]) for key, _, template in columns])
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    return '\n'.join('  '.join(cell.rjust(width) if i else cell.ljust(width)
                               for i, (cell, width) in enumerate(zip(line, widths)))
                     for line in cells) + '\n'


def run_compare(args: argparse.Namespace, out) -> None:
    """`compare`: table or JSON of every method's figures."""
    _check_tolerance(args)
    if not args.mode:
        raise UsageError('compare needs at least one --mode F:Z')
    rows = compare_methods(_names(args.methods), args.start, args.goal, _limits(args), args.mode,
                           args.plant_mode, args.tolerance, args.uncertainty)
    if args.json:
        json.dump(rows, out, indent=1)
        out.write('\n')
    else:
        out.write(_format_table(rows))


def run_bench(args: argparse.Namespace, out) -> None:
    """`bench`: timings of planning, sampling, replanning, the simulator (and the node)."""
    from . import bench

    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds >= 1.0):
        raise UsageError(f'--seconds must be finite and >= 1, got {args.seconds}')
    if args.goals is not None and args.goals < 1:
        raise UsageError(f'--goals must be >= 1, got {args.goals}')
    method = args.method or bench.DEFAULT_ROS_METHOD
    MotionPlanner.from_method(method, JointLimits(1.0, 1.0, 1.0), [Mode(1.0, 0.0)])
    report = bench.run(quick=args.quick, ros=args.ros, seconds=args.seconds, goals=args.goals,
                       method=method, log=lambda text: sys.stderr.write(f'bench: {text}\n'))
    bench.write_report(report, out, args.json)


def _names(text: Optional[str]) -> List[str]:
    return [name.strip() for name in (text or '').split(',') if name.strip()]


def run_benchmark(args: argparse.Namespace, out) -> None:
    """`benchmark`: settle ratios of every method on the case list, as tables or JSON."""
    from . import benchmark

    methods = _names(args.methods) or list(benchmark.DEFAULT_METHODS)
    for method in methods:
        if method not in ('auto', 'auto_shaped'):
            parse_method(method)
    if args.limit is not None and args.limit < 1:
        raise UsageError(f'--limit must be >= 1, got {args.limit}')
    cases = benchmark.load_cases(args.cases)
    report = benchmark.run(cases, methods, args.limit,
                           log=lambda text: sys.stderr.write(f'benchmark: {text}\n'))
    if args.json:
        json.dump(report, out, indent=1)
        out.write('\n')
    else:
        out.write(benchmark.format_report(report))


def run_figures(args: argparse.Namespace, out) -> None:
    """`figures`: write the PNG files and print their paths."""
    from . import figures

    for path in figures.write_figures(args.out, _names(args.only)):
        out.write(f'{path}\n')


COMMANDS = {'plan': run_plan, 'compare': run_compare, 'bench': run_bench,
            'benchmark': run_benchmark, 'figures': run_figures}


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad arguments)."""
    try:
        args = build_parser().parse_args(argv)
        COMMANDS[args.command](args, sys.stdout)
    except (UsageError, ValueError) as error:
        sys.stderr.write(f'vibration-shaping: error: {error}\n')
        return 2
    except RuntimeError as error:
        sys.stderr.write(f'vibration-shaping: {error}\n')
        return 1
    except BrokenPipeError:
        return 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
