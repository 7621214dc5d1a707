"""
`vibration-shaping synchronization`: none vs time vs phase on one goal of an arm.

The arm's joints (a parameter file, default the installed small_arm.yaml) move from rest at 0
to GOALS with one method, synchronised each way (core/synchronization.py). Per way: the
duration (until the last joint rests), the largest joint-space distance from the straight
line between start and goal (joint units), and residual vibration after the move, as the
largest envelope over the joints of: each joint's own modes (the per-joint model of the
flexible_axis_sim), and every mode of the arm (as if each mode were seen from every joint:
an arm's bending mode is excited by several joints, and only 'phase' shapes each joint for the
others' modes). `--plot FILE` draws the joint-space path of the two joints that move farthest.

Run: vibration-shaping synchronization [--params FILE] [--method M] [--json] [--plot FILE]
"""
from __future__ import annotations

import argparse
import json
from typing import Dict, List, Sequence, TextIO

import numpy as np

from .jtc_points import Arm, GOALS, load_arm
from .tables import text_table
from ..core.flexible_axis import FlexibleAxis
from ..core.methods import MotionPlanner
from ..core.metrics import residual_amplitude
from ..core.shaped_motion import ShapedMotion
from ..core.synchronization import (path_deviation, phase_modes, planned_together,
                                    SYNCHRONIZATIONS)

DEFAULT_METHOD = 'damped_jerk+zv'


Ways = Dict[str, List[ShapedMotion]]
"""The arm's motions by synchronisation."""


def plan_ways(planners: Sequence[MotionPlanner]) -> Ways:
    """Return the arm's motions to GOALS from rest at 0, for each synchronisation."""
    return {way: planned_together(planners, [0.0] * len(planners), GOALS, 0.0, way)
            for way in SYNCHRONIZATIONS}


def measure(arm: Arm, planners: Sequence[MotionPlanner], ways: Ways) -> List[Dict[str, object]]:
    """One row per synchronisation: duration, path deviation and residuals (see the module)."""
    every = [FlexibleAxis.from_modes([mode]) for mode in phase_modes(planners)]
    rows = []
    for way, motions in ways.items():
        own = max(residual_amplitude(FlexibleAxis.from_modes(modes), motion)
                  for (_, _, modes), motion in zip(arm, motions))
        cross = max(residual_amplitude(axis, motion) for axis in every for motion in motions)
        rows.append({'synchronization': way,
                     'duration_s': max(motion.end_time for motion in motions),
                     'path_deviation': path_deviation(motions, [0.0] * len(arm), GOALS),
                     'residual_own_modes': own, 'residual_every_mode': cross})
    return rows


def plot(arm: Arm, method: str, ways: Ways, path: str) -> None:
    """Draw the joint-space path of the two joints that move farthest, for each way."""
    from matplotlib.figure import Figure

    first, second = np.argsort(np.abs(GOALS))[::-1][:2]
    figure = Figure(figsize=(6.4, 4.8), layout='constrained')
    axes = figure.add_subplot()
    axes.plot([0.0, GOALS[first]], [0.0, GOALS[second]], color='0.6', lw=4, alpha=0.5,
              label='straight line')
    for way, motions in ways.items():
        end = max(motion.end_time for motion in motions)
        times = np.linspace(0.0, end, 2001)
        axes.plot(motions[first].evaluate(times, 1)[0], motions[second].evaluate(times, 1)[0],
                  label=way, lw=1.2)
    axes.set_xlabel(f'{arm[first][0]} (rad)')
    axes.set_ylabel(f'{arm[second][0]} (rad)')
    axes.set_title(f'{method}: joint-space path by synchronization')
    axes.legend()
    figure.savefig(path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping synchronization`."""
    parser.add_argument('--params', metavar='FILE',
                        help='parameter file of the arm (default: the installed small_arm.yaml)')
    parser.add_argument('--method', default=DEFAULT_METHOD,
                        help=f'profile+shaper of every joint (default {DEFAULT_METHOD})')
    parser.add_argument('--json', action='store_true', help='the figures as JSON')
    parser.add_argument('--plot', metavar='FILE', help='draw the joint-space paths (PNG)')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Run `synchronization`: none, time and phase on the arm's goal."""
    arm = load_arm(args.params)
    planners = [MotionPlanner.from_method(args.method, limits, modes)
                for _, limits, modes in arm]
    ways = plan_ways(planners)
    rows = measure(arm, planners, ways)
    if args.json:
        json.dump(rows, out, indent=1)
        out.write('\n')
    else:
        out.write(f'{args.method}, goals {", ".join(f"{g:g}" for g in GOALS)} rad from rest '
                  f'at 0\n')
        out.writelines(line + '\n' for line in text_table(
            ['synchronization', 'duration s', 'path deviation', 'residual (own modes)',
             'residual (every mode)'],
            [[row['synchronization'], f'{row["duration_s"]:.3f}',
              f'{row["path_deviation"]:.2e}', f'{row["residual_own_modes"]:.2e}',
              f'{row["residual_every_mode"]:.2e}'] for row in rows]))
    if args.plot:
        plot(arm, args.method, ways, args.plot)
