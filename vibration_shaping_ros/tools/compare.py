"""
`vibration-shaping compare`: settle time and residual vibration of several methods on one move.

The plant may differ from the model the methods are planned with (--plant-mode). With
--frequency-scale the plant's modes follow that schedule in the joint's position (simulated as
a time-varying plant, core/scheduled_axis.py) unless --plant-frequency-scale gives another;
the default methods then include the scheduled ones (SCHEDULED_METHODS).
"""
from __future__ import annotations

import argparse
import json
from typing import Dict, List, Optional, Sequence, TextIO

from .arguments import frequency_scale, mode, names, UsageError
from .plan import add_auto_arguments, add_move_arguments, check_auto_arguments, limits_of, \
    make_planner
from .tables import text_table
from ..core.flexible_axis import FlexibleAxis
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner, PROFILES
from ..core.metrics import evaluate_motion
from ..core.schedule import FrequencySchedule
from ..core.scheduled_axis import ScheduledAxis

DEFAULT_METHODS = PROFILES + ('ruckig+zv', 'ruckig+zvd', 'ruckig+ei', 'trapezoid+zv', 'auto')
"""Methods `compare` runs when --methods is not given."""

SCHEDULED_METHODS = ('ruckig+zvd@start', 'ruckig+zvd@end', 'ruckig+2hump_ei@range',
                     'ruckig+ei@phases', 'jerk_limited@phases', 'damped_jerk@phases',
                     'ruckig+zv@edges', 'ruckig+zvd@edges')
"""Methods added to the default ones when the modes follow a schedule."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `compare`."""
    add_move_arguments(parser)
    parser.add_argument('--plant-mode', type=mode, action='append', default=[],
                        metavar='F:Z', help='true plant mode (default: the design modes)')
    parser.add_argument('--plant-frequency-scale', type=frequency_scale,
                        metavar='Q:S[,Q:S...]',
                        help="the plant's schedule (default: --frequency-scale's)")
    add_auto_arguments(parser)
    parser.add_argument('--methods',
                        help='comma-separated methods (default: all; with a schedule the '
                             'scheduled ones too)')
    parser.add_argument('--json', action='store_true', help='JSON list instead of a table')


def compare_methods(methods: Sequence[str], start: float, goal: float, limits: JointLimits,
                    modes: Sequence[Mode], plant_modes: Sequence[Mode],
                    tolerance: float, uncertainty: float = 0.0,
                    schedule: Optional[FrequencySchedule] = None,
                    plant_schedule: Optional[FrequencySchedule] = None
                    ) -> List[Dict[str, object]]:
    """
    One row per method: the figures of `evaluate_motion` on the plant `plant_modes`.

    The plant follows `plant_schedule`, else `schedule`, in the joint's position (constant
    without either); the methods are planned on `modes` and `schedule`.
    """
    plant_schedule = plant_schedule or schedule
    if plant_schedule is None:
        axis = FlexibleAxis.from_modes(plant_modes or modes)
    else:
        axis = ScheduledAxis(tuple(plant_modes or modes), plant_schedule).along(goal)
    reference = MotionPlanner('trapezoid', limits, tuple(modes)).plan(start, goal, 0.0)
    rows = []
    for method in methods:
        planner = make_planner(method, limits, modes, tolerance, uncertainty, schedule)
        motion = planner.plan(start, goal, 0.0)
        report = evaluate_motion(axis, motion, tolerance, reference, limits)
        rows.append({'method': method, 'description': planner.describe(motion),
                     **vars(report)})
    return rows


def format_table(rows: Sequence[Dict[str, object]]) -> str:
    """Return the rows of compare_methods as an aligned text table."""
    columns = [('method', 'method', '{}'), ('duration_s', 'duration s', '{:.4f}'),
               ('settle_time_s', 'settle s', '{:.4f}'), ('residual_m', 'residual m', '{:.3e}'),
               ('residual_pct_E', 'resid E %', '{:.3f}'),
               ('residual_pct_S', 'resid S %', '{:.3f}'),
               ('peak_velocity', 'peak v', '{:.4g}'), ('peak_acceleration', 'peak a', '{:.4g}'),
               ('peak_jerk', 'peak j', '{:.4g}'), ('limits_ok', 'limits', '{}')]
    return '\n'.join(text_table([title for _, title, _ in columns],
                                [[template.format(row[key]) for key, _, template in columns]
                                 for row in rows])) + '\n'


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Print the table (or JSON) of every method's figures."""
    check_auto_arguments(args)
    if not args.mode:
        raise UsageError('compare needs at least one --mode F:Z')
    methods = names(args.methods) or list(DEFAULT_METHODS) + (
        list(SCHEDULED_METHODS) if args.frequency_scale is not None else [])
    rows = compare_methods(methods, args.start, args.goal, limits_of(args), args.mode,
                           args.plant_mode, args.tolerance, args.uncertainty,
                           args.frequency_scale, args.plant_frequency_scale)
    if args.json:
        json.dump(rows, out, indent=1)
        out.write('\n')
    else:
        out.write(format_table(rows))
