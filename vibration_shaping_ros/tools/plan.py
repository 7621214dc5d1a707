"""
`vibration-shaping plan`: plan one move and write its samples or summary.

The move options (--start, --goal, limits, --mode) and the planner of a method are shared with
`compare`. With --frequency-scale the modes follow a schedule in the joint's own position:
'PROFILE[+SHAPER]@WHERE' methods (core/scheduled_planning.py) are tuned to it, and `auto` is
the scheduled auto (core/scheduled_auto.py).
"""
from __future__ import annotations

import argparse
import csv
from dataclasses import replace
import json
import math
from typing import Dict, Optional, Sequence, TextIO, Union

import numpy as np

from .arguments import check_positive, frequency_scale, mode, UsageError
from ..core.auto import AutoPlanner
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.schedule import FrequencySchedule
from ..core.scheduled_auto import ScheduledAutoPlanner
from ..core.scheduled_planning import ScheduledPlanner

COLUMNS = ['t', 'position', 'velocity', 'acceleration', 'jerk']


def add_move_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of one move: start, goal, limits, design modes."""
    parser.add_argument('--start', type=float, default=0.0, help='start position (m or rad)')
    parser.add_argument('--goal', type=float, required=True, help='goal position')
    parser.add_argument('--vmax', type=float, required=True, help='max velocity (unit/s)')
    parser.add_argument('--amax', type=float, required=True, help='max acceleration (unit/s^2)')
    parser.add_argument('--jmax', type=float, default=math.inf, help='max jerk (unit/s^3)')
    parser.add_argument('--min-position', type=float, help='lower position bound')
    parser.add_argument('--max-position', type=float, help='upper position bound')
    parser.add_argument('--mode', type=mode, action='append', default=[], metavar='F:Z',
                        help='design mode, frequency (Hz) and damping ratio; repeatable, the '
                             'first is the one jerk_limited and damped_jerk tune to')
    parser.add_argument('--frequency-scale', type=frequency_scale, metavar='Q:S[,Q:S...]',
                        help='every mode frequency times S at the joint position Q, piecewise '
                             'linear, clamped beyond the end points (e.g. 0:1,1.5:0.7); '
                             "enables the methods 'profile[+shaper]@start|mid|end|range|"
                             "phases|edges'")


def limits_of(args: argparse.Namespace) -> JointLimits:
    """Return the JointLimits of the move options."""
    return JointLimits(args.vmax, args.amax, args.jmax, args.min_position, args.max_position)


def add_auto_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `auto`: settle tolerance and frequency uncertainty."""
    parser.add_argument('--tolerance', type=float, default=1e-4,
                        help='settle tolerance on the deflection (m, default 1e-4)')
    parser.add_argument('--uncertainty', type=float, default=0.0,
                        help='relative error of the mode frequencies auto must withstand '
                             '(0.1 = +-10 %%, default 0)')


def check_auto_arguments(args: argparse.Namespace) -> None:
    """Raise UsageError for a tolerance or uncertainty out of range."""
    check_positive('--tolerance', args.tolerance)
    if not (math.isfinite(args.uncertainty) and 0.0 <= args.uncertainty < 0.5):
        raise UsageError(f'--uncertainty must satisfy 0 <= u < 0.5, got {args.uncertainty}')


Planner = Union[MotionPlanner, AutoPlanner, ScheduledPlanner, ScheduledAutoPlanner]
"""What make_planner returns: each has method, limits, plan, hold and describe."""


def make_planner(method: str, limits: JointLimits, modes: Sequence[Mode],
                 tolerance: float = 1e-4, uncertainty: float = 0.0,
                 schedule: Optional[FrequencySchedule] = None) -> Planner:
    """
    Return the planner of 'profile[+shaper]' (MotionPlanner) or 'auto' (AutoPlanner).

    With a `schedule` (or an '@' placement in `method`): ScheduledPlanner, and for 'auto'
    ScheduledAutoPlanner.
    """
    if schedule is not None or '@' in method:
        schedule = schedule or FrequencySchedule.constant()
        if method == 'auto':
            return ScheduledAutoPlanner(limits, modes, schedule, tolerance, uncertainty)
        return ScheduledPlanner(method, limits, tuple(modes), schedule)
    if method == 'auto':
        return AutoPlanner(limits, modes, tolerance, uncertainty)
    return MotionPlanner.from_method(method, limits, modes)


def breaks_limits(limits: JointLimits, motion) -> bool:
    """Return True if the motion breaks the joint's real limits (jerk included)."""
    return bool(replace(motion, limits=limits).limit_violations())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `plan`."""
    add_move_arguments(parser)
    parser.add_argument('--method', default='damped_jerk',
                        help="profile or 'profile+shaper' (default damped_jerk)")
    parser.add_argument('--rate', type=float, default=1000.0, help='sample rate (Hz)')
    add_auto_arguments(parser)
    output = parser.add_mutually_exclusive_group()
    output.add_argument('--csv', metavar='FILE', help="write samples as CSV ('-' = stdout)")
    output.add_argument('--json', action='store_true', help='summary and samples as JSON')


def _summary(planner: Planner, motion, samples: np.ndarray) -> Dict[str, object]:
    velocity, acceleration, jerk, (low, high) = motion.peaks()
    return {'method': planner.method, 'description': planner.describe(motion),
            'duration_s': motion.duration, 'peak_velocity': velocity,
            'peak_acceleration': acceleration, 'peak_jerk': jerk,
            'limits_ok': not breaks_limits(planner.limits, motion),
            'samples': int(samples.shape[1])}


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Sample the motion at --rate from its start to its end (inclusive)."""
    check_positive('--rate', args.rate)
    check_auto_arguments(args)
    planner = make_planner(args.method, limits_of(args), args.mode, args.tolerance,
                           args.uncertainty, args.frequency_scale)
    motion = planner.plan(args.start, args.goal, 0.0)
    count = int(math.floor(motion.duration * args.rate + 1e-9)) + 1
    times = np.append(np.arange(count) / args.rate, [motion.end_time])
    times = np.unique(times)
    samples = np.vstack([times, motion.evaluate(times)])
    summary = _summary(planner, motion, samples)
    if args.json:
        summary['columns'] = COLUMNS
        summary['data'] = samples.T.tolist()
        json.dump(summary, out, indent=1)
        out.write('\n')
        return
    if args.csv:
        target = out if args.csv == '-' else open(args.csv, 'w', newline='')
        try:
            writer = csv.writer(target)
            writer.writerow(COLUMNS)
            writer.writerows(samples.T.tolist())
        finally:
            if target is not out:
                target.close()
        if args.csv == '-':
            return
    for key, value in summary.items():
        out.write(f'{key:18s} {value:.6g}\n' if isinstance(value, float)
                  else f'{key:18s} {value}\n')
