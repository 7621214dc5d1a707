"""
What a joint_trajectory_controller executes of a planned trajectory: uniform points vs exact ones.

A ros2_control joint_trajectory_controller interpolates between the points of a trajectory (the
quintic matching p, v, a at both ends; core/hermite.py). Two ways of writing the same planned
motion of the example arm as points:

- before: the motion sampled every 1 / RATE_HZ s (the node's ~/planned_trajectory until it
  used controller_points);
- after: core.controller_points (a point at every instant where a derivative jumps, between
  them only as many as the Hermite error bound asks for).

For each case (method, goals of the arm's joints, synchronisation, replanned or not) it
prints: the number of points, the time to build them (median of REPEATS, the core only, no
message), the largest position error of the interpolation against the motion (relative to
each joint's range of motion, at SAMPLES instants per segment) and the largest |v|, |a|, |j|
of the interpolation over the joint's limit (jerk exactly per segment, velocity and
acceleration at SAMPLES instants), minus 1: > 0 is a limit broken. The interpolation is
evaluated in double precision in core/hermite.py's form (relative to each segment's start),
which rounds less than the controller's own form (absolute positions): on segments shorter
than a millisecond the controller's rounding adds to the jerk (see core/controller_points.py).

Run: vibration-shaping jtc-points [--params FILE] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from typing import Dict, List, Optional, Sequence, TextIO, Tuple

import numpy as np

from .executables import PACKAGE
from ..core.auto import AutoPlanner
from ..core.controller_points import controller_points, schedule_derivatives
from ..core.hermite import interpolant
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.reference import derivatives_at
from ..core.shaped_motion import evaluate_schedule, ShapedMotion
from ..core.synchronization import planned_together, SYNCHRONIZATIONS

RATE_HZ = 500.0
"""Rate of the uniform points (the example arm's rate_hz)."""

METHODS = ('damped_jerk+zv', 'ruckig+zvd', 'jerk_limited+none', 'quintic+ei', 'auto')
PHASE_METHODS = ('damped_jerk+zv', 'jerk_limited+none')
"""Those of METHODS that phase synchronisation takes on the arm (few enough impulses)."""
GOALS = (0.9, -0.4, -0.5, 0.6)
"""Goals of the arm's joints (rad), all from rest at 0."""

REPLAN = (0.45, (-0.3, 0.2, 0.4, -0.6))
"""Replanned cases: at this instant (s), every joint gets these goals."""

SAMPLES = 17
REPEATS = 5

Arm = List[Tuple[str, JointLimits, Tuple[Mode, ...]]]


def load_arm(path: Optional[str] = None) -> Arm:
    """Return (name, limits, modes) of each joint of a parameter file (default small_arm)."""
    import yaml

    if path is None:
        from ament_index_python.packages import get_package_share_directory
        import os

        path = os.path.join(get_package_share_directory(PACKAGE), 'config', 'small_arm.yaml')
    with open(path) as stream:
        parameters = yaml.safe_load(stream)['/**']['ros__parameters']
    arm = []
    for name in parameters['joint_names']:
        joint = parameters['joints'][name]
        limits = JointLimits(joint['max_velocity'], joint['max_acceleration'],
                             joint['max_jerk'], joint['min_position'], joint['max_position'])
        modes = tuple(Mode(f, z) for f, z in zip(joint['frequencies_hz'],
                                                 joint['damping_ratios']))
        arm.append((name, limits, modes))
    return arm


def schedules_of(arm: Arm, method: str, synchronization: str, replan: bool
                 ) -> List[List[ShapedMotion]]:
    """Plan the arm's case: GOALS from rest at 0, synchronised so, replanned or not."""
    if method == 'auto':
        planners = [AutoPlanner(limits, modes) for _, limits, modes in arm]
    else:
        planners = [MotionPlanner.from_method(method, limits, modes) for _, limits, modes in arm]
    motions = planned_together(planners, [0.0] * len(arm), GOALS, 0.0, synchronization)
    schedules = [[motion] for motion in motions]
    if replan:
        instant, goals = REPLAN
        for schedule, goal in zip(schedules, goals):
            replanned = schedule[-1].replanned(instant, goal)
            if replanned is not None:
                schedule.append(replanned)
    return schedules


def uniform_points(schedules: Sequence[Sequence[ShapedMotion]], start: float
                   ) -> Tuple[np.ndarray, np.ndarray]:
    """Sample the motion every 1 / RATE_HZ from `start` to rest: times (n,), (3, n, joints)."""
    end = max(schedule[-1].end_time for schedule in schedules)
    count = max(1, math.ceil((end - start) * RATE_HZ - 1e-9))
    times = start + np.rint(np.arange(count + 1) / RATE_HZ * 1e9) * 1e-9
    states = np.stack([schedule_derivatives(schedule, times, 3) for schedule in schedules],
                      axis=-1)
    states[1:, -1] = 0.0
    return times, states


def executed(times: np.ndarray, states: np.ndarray, schedules, limits: np.ndarray
             ) -> Dict[str, float]:
    """Interpolate `states` (3, n, joints) at `times` as the controller does; measure it."""
    widths = np.diff(times)[:, None]
    p, v, a = states
    c = interpolant(5, p[1:] - p[:-1], v[:-1], a[:-1], v[1:], a[1:], widths)  # (seg, j, 6)
    local = widths[:, :, None] * np.linspace(0.0, 1.0, SAMPLES)[None, None, :]
    # (4, segments, samples, joints), one joint at a time as reference.derivatives_at takes
    values = np.stack([derivatives_at(np.repeat(c[:, j], SAMPLES, axis=0), local[:, 0].ravel(),
                                      4).reshape(4, -1, SAMPLES) for j in range(p.shape[1])],
                      axis=-1)
    values[0] += p[:-1, None, :]
    # the jerk is quadratic in u: its extremes are at the ends and the vertex
    jerk_ends = np.abs(values[3][:, [0, -1]]).max(axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        vertex = np.clip(-c[..., 4] * 24.0 / (120.0 * c[..., 5]), 0.0, widths)
    vertex = np.nan_to_num(vertex)
    jerk_vertex = np.abs(6.0 * c[..., 3] + 24.0 * c[..., 4] * vertex
                         + 60.0 * c[..., 5] * vertex ** 2)
    jerk = np.maximum(jerk_ends, jerk_vertex)
    instants = (times[:-1, None] + local[:, 0]).ravel()
    error, ranges = 0.0, []
    for j, schedule in enumerate(schedules):
        motion = evaluate_schedule(schedule, instants)[0]
        span = np.ptp(evaluate_schedule(schedule, np.linspace(times[0], times[-1], 4001))[0])
        ranges.append(span)
        error = max(error, float(np.max(np.abs(values[0][..., j].ravel() - motion))
                                 / max(span, 1e-12)))
    peaks = [np.max(np.abs(values[1]), axis=(0, 1)), np.max(np.abs(values[2]), axis=(0, 1)),
             np.max(jerk, axis=0)]
    over = [float(np.max(peak / limit) - 1.0) for peak, limit in zip(peaks, limits)]
    return {'points': int(len(times)), 'position_error': error, 'velocity_over': over[0],
            'acceleration_over': over[1], 'jerk_over': over[2]}


def _median_time(build, repeats: int = REPEATS) -> float:
    """Median wall time (s) of `build()`."""
    spans = []
    for _ in range(repeats):
        began = time.perf_counter()
        build()
        spans.append(time.perf_counter() - began)
    return float(np.median(spans))


def run(arm: Arm) -> List[Dict[str, object]]:
    """Measure every case: a list of {case, before: {...}, after: {...}}."""
    limits = np.array([[joint[1].max_velocity, joint[1].max_acceleration, joint[1].max_jerk]
                       for joint in arm]).T
    rows = []
    for method in METHODS:
        for synchronization in SYNCHRONIZATIONS:
            if synchronization == 'phase' and method not in PHASE_METHODS:
                continue
            for replan in (False, True):
                schedules = schedules_of(arm, method, synchronization, replan)
                start = REPLAN[0] if replan else 0.0
                before = executed(*uniform_points(schedules, start), schedules, limits)
                before['build_s'] = _median_time(lambda: uniform_points(schedules, start))
                points = controller_points(schedules, start)
                # (METHODS are quintic: their points carry accelerations)
                states = np.stack([points.positions, points.velocities, points.accelerations])
                after = executed(points.times, states, schedules, limits)
                after['build_s'] = _median_time(lambda: controller_points(schedules, start))
                name = (method + ('' if synchronization == 'none' else f' {synchronization}')
                        + (' replan' if replan else ''))
                rows.append({'case': name, 'before': before, 'after': after})
    return rows


def write_report(rows: List[Dict[str, object]], out: TextIO, as_json: bool) -> None:
    """Print the table (or JSON)."""
    if as_json:
        json.dump(rows, out, indent=1)
        out.write('\n')
        return
    out.write(f'{"case":32s} {"points":>11s} {"build ms":>11s} {"pos err":>17s} '
              f'{"v over":>17s} {"a over":>17s} {"jerk over":>17s}\n')
    out.write(f'{"":32s} {"before/after":>11s}\n')
    for row in rows:
        b, a = row['before'], row['after']
        out.write(f'{row["case"]:32s} {b["points"]:5d}/{a["points"]:<5d} '
                  f'{1e3 * b["build_s"]:5.1f}/{1e3 * a["build_s"]:<5.1f} '
                  f'{b["position_error"]:8.1e}/{a["position_error"]:<8.1e} '
                  f'{b["velocity_over"]:8.1e}/{a["velocity_over"]:<8.1e} '
                  f'{b["acceleration_over"]:8.1e}/{a["acceleration_over"]:<8.1e} '
                  f'{b["jerk_over"]:8.1e}/{a["jerk_over"]:<8.1e}\n')
    worst = max(row['after']['jerk_over'] for row in rows)
    out.write(f'after: largest jerk over its limit {worst:.1e} (relative); largest position '
              f'error {max(row["after"]["position_error"] for row in rows):.1e}\n')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping jtc-points`."""
    parser.add_argument('--params', metavar='FILE',
                        help='parameter file of the arm (default: the installed small_arm.yaml)')
    parser.add_argument('--json', action='store_true', help='the figures as JSON')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """`jtc-points`: uniform vs exact points of the arm's moves, as the controller runs them."""
    write_report(run(load_arm(args.params)), out, args.json)
