"""
`vibration-shaping shape`: shape a given joint trajectory (a MoveIt plan) and report what it costs.

Input (INPUT.yaml or INPUT.csv), interpreted between points as a joint_trajectory_controller
does (core/trajectory_shaping.py):
- YAML: a trajectory_msgs/JointTrajectory as a dict (`ros2 topic echo` prints one; the header
  is ignored): `joint_names`, `points`, each with `time_from_start` (seconds, or {sec, nanosec}),
  `positions` and optionally `velocities`, `accelerations`;
- CSV: a header `time` then the joint names (positions), optionally `NAME.velocity` and
  `NAME.acceleration` columns; one row per point.

The joints (limits, modes) come from a parameter file (--joints; the example arm's by default).
Printed: the time scale applied, the durations in and out, the largest joint-space deviation of
the shaped path from the input path, and per joint the residual vibration of the output and of
the input on the joint's flexible model. --out writes the shaped trajectory, as points whose
controller interpolation is the shaped motion (core/controller_points.py), in either format.
"""
from __future__ import annotations

import argparse
import csv
from dataclasses import replace
import json
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, TextIO

import numpy as np

from .arguments import check_positive, UsageError
from .executables import config_path
from .jtc_points import load_arm
from ..core.controller_points import ControllerPoints
from ..core.shaped_motion import ShapedMotion
from ..core.shapers import identity
from ..core.trajectory_shaping import (DEFAULT_METHOD, JointModel, JointTrajectory,
                                       output_peaks, shape_trajectory, ShapedTrajectory,
                                       TrajectoryPoint, TrajectoryRefused)

VELOCITY, ACCELERATION = '.velocity', '.acceleration'
"""Suffixes of the velocity and acceleration columns of a CSV trajectory."""


def _seconds(value: object) -> float:
    """Return time_from_start in seconds: a number, or {sec, nanosec}."""
    if isinstance(value, dict):
        return int(value.get('sec', 0)) + int(value.get('nanosec', 0)) * 1e-9
    return float(value)


def read_trajectory(path: str) -> JointTrajectory:
    """Read a trajectory from a YAML or CSV file (module docstring); raises UsageError."""
    try:
        with open(path, newline='') as stream:
            if path.lower().endswith('.csv'):
                return _from_rows(list(csv.reader(stream)), path)
            import yaml
            data = yaml.safe_load(stream)
    except OSError as error:
        raise UsageError(f'cannot read {path}: {error.strerror}') from None
    if not isinstance(data, dict) or 'points' not in data or 'joint_names' not in data:
        raise UsageError(f'{path}: expected a mapping with joint_names and points')
    try:
        points = tuple(TrajectoryPoint(_seconds(point.get('time_from_start', 0.0)),
                                       point.get('positions') or (),
                                       point.get('velocities') or (),
                                       point.get('accelerations') or (),
                                       point.get('effort') or ())
                       for point in data['points'])
    except (AttributeError, TypeError, ValueError) as error:
        raise UsageError(f'{path}: a point is not readable: {error}') from None
    return JointTrajectory(tuple(data['joint_names']), points)


def _from_rows(rows: List[List[str]], path: str) -> JointTrajectory:
    """Return the trajectory of CSV rows: time, names, NAME.velocity, NAME.acceleration."""
    if not rows or not rows[0] or rows[0][0].strip() != 'time':
        raise UsageError(f"{path}: the first column must be 'time'")
    header = [title.strip() for title in rows[0]]
    names = [title for title in header[1:] if not title.endswith((VELOCITY, ACCELERATION))]
    column = {title: index for index, title in enumerate(header)}

    def field(values: List[float], suffix: str) -> tuple:
        if not all(name + suffix in column for name in names):
            return ()
        return tuple(values[column[name + suffix]] for name in names)

    points = []
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            values = [float(cell) for cell in row]
        except ValueError:
            raise UsageError(f'{path}: line {number} is not all numbers') from None
        if len(values) != len(header):
            raise UsageError(f'{path}: line {number} has {len(values)} values for '
                             f'{len(header)} columns')
        points.append(TrajectoryPoint(values[0], tuple(values[column[n]] for n in names),
                                      field(values, VELOCITY), field(values, ACCELERATION)))
    return JointTrajectory(tuple(names), tuple(points))


def write_points(points: ControllerPoints, names: Sequence[str], path: str) -> None:
    """Write controller points as a trajectory file (YAML, or CSV by its suffix)."""
    columns = [points.positions, points.velocities]
    if points.accelerations is not None:
        columns.append(points.accelerations)
    with open(path, 'w', newline='') as stream:
        if path.lower().endswith('.csv'):
            writer = csv.writer(stream)
            suffixes = ['', VELOCITY, ACCELERATION][:len(columns)]
            writer.writerow(['time'] + [name + suffix for suffix in suffixes for name in names])
            for index, offset in enumerate(points.offsets_ns.tolist()):
                writer.writerow([repr(offset * 1e-9)]
                                + [repr(float(x)) for field in columns for x in field[index]])
            return
        import yaml
        keys = ('positions', 'velocities', 'accelerations')
        yaml.safe_dump({'joint_names': list(names), 'points': [
            {'time_from_start': {'sec': offset // 1_000_000_000,
                                 'nanosec': offset % 1_000_000_000},
             **{key: field[index].tolist() for key, field in zip(keys, columns)}}
            for index, offset in enumerate(points.offsets_ns.tolist())]}, stream,
            default_flow_style=None, sort_keys=False)


def _of_limits(motion: ShapedMotion, prefix: str) -> Dict[str, float]:
    """Return the peak |v|, |a|, |j| of a motion over its limits (0 for an unbounded one)."""
    peaks, _ = output_peaks(motion)
    return {f'{prefix}{kind}_of_limit': float(peak / limit) if math.isfinite(limit) else 0.0
            for kind, peak, limit in zip(('velocity', 'acceleration', 'jerk'), peaks,
                                         motion.limits.as_tuple())}


def summary(shaped: ShapedTrajectory, points: ControllerPoints,
            frequency_scale: float = 1.0) -> Dict[str, object]:
    """Return the figures of a shaped trajectory, as the command prints them."""
    joints = []
    for name, motion, given, residual in zip(shaped.joint_names, shaped.motions, shaped.inputs,
                                             shaped.residuals(frequency_scale)):
        row: Dict[str, object] = {'joint': name}
        row.update(_of_limits(replace(motion, reference=given, smoothing=None,
                                      shaper=identity()), 'input_'))
        row.update(_of_limits(motion, ''))
        if residual is not None:
            row.update(residual_input=residual.input_amplitude,
                       residual_output=residual.output_amplitude,
                       residual_pct=residual.percent)
        joints.append(row)
    return {'method': shaped.method, 'chain': 'common' if shaped.common_chain else 'joint',
            'time_scale': shaped.time_scale, 'transition_s': shaped.transition_duration,
            'input_duration_s': shaped.input_duration, 'output_duration_s': shaped.duration,
            'path_deviation': shaped.path_deviation, 'points': int(len(points.times)),
            'plant_scale': frequency_scale, 'joints': joints}


def format_summary(figures: Dict[str, object]) -> str:
    """Return the summary as text lines."""
    lines = [f'{key:18s} {value:.6g}' if isinstance(value, float) else f'{key:18s} {value}'
             for key, value in figures.items() if key != 'joints']
    lines.append(f'{"":16s} {"input v, a, j / limit":>26s} {"shaped v, a, j / limit":>26s} '
                 f'{"residual in":>11s} {"out":>10s} {"out/in %":>9s}')
    for row in figures['joints']:
        ratios = [f'{row[prefix + kind + "_of_limit"]:8.3f}' for prefix in ('input_', '')
                  for kind in ('velocity', 'acceleration', 'jerk')]
        residual = (f'{row["residual_input"]:11.3e} {row["residual_output"]:10.3e} '
                    f'{row["residual_pct"]:9.3g}' if 'residual_pct' in row else '')
        lines.append(f'{row["joint"]:16s} {" ".join(ratios[:3])} {" ".join(ratios[3:])} '
                     f'{residual}')
    return '\n'.join(lines) + '\n'


def plot(shaped: ShapedTrajectory, path: str) -> None:
    """Draw the joints' positions in and out, and the path of the first two joints (PNG)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 4.5), dpi=100, layout='constrained')
    over_time, in_space = figure.subplots(1, 2, width_ratios=(3, 2))
    times = np.linspace(shaped.start_time, shaped.end_time, 2000)
    for name, motion, given in zip(shaped.joint_names, shaped.motions, shaped.inputs):
        line, = over_time.plot(times, given.evaluate(times), '--', linewidth=1)
        over_time.plot(times, motion.evaluate(times)[0], color=line.get_color(), label=name)
    over_time.set(xlabel='time (s)', ylabel='position', title='input (dashed) and shaped')
    over_time.legend(fontsize='small')
    if len(shaped.motions) >= 2:
        path_in = [reference.evaluate(times) for reference in shaped.references[:2]]
        path_out = [motion.evaluate(times)[0] for motion in shaped.motions[:2]]
        in_space.plot(*path_in, '--', label='input path (time-scaled)')
        in_space.plot(*path_out, label=f'shaped (deviation {shaped.path_deviation:.2g})')
        in_space.set(xlabel=shaped.joint_names[0], ylabel=shaped.joint_names[1],
                     title='joint-space path')
        in_space.legend(fontsize='small')
    figure.savefig(path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `shape`."""
    parser.add_argument('input', metavar='INPUT', help='trajectory file, .yaml or .csv')
    parser.add_argument('--joints', metavar='FILE',
                        help='parameter file with joint_names and joints (limits, modes; '
                             'default: the example arm, config/small_arm.yaml)')
    parser.add_argument('--method', default=DEFAULT_METHOD,
                        help=f"'profile+shaper' of the chain (default {DEFAULT_METHOD}): the "
                             'profile chooses the smoothing filter (jerk_limited, damped_jerk) '
                             'or none')
    parser.add_argument('--chain', choices=('common', 'joint'), default='common',
                        help='one chain with every mode for all joints (default), or each '
                             "joint's own")
    parser.add_argument('--start', metavar='P,P,...',
                        help="current positions (the trajectory's joint order), at rest: a "
                             'trajectory starting elsewhere is joined by a straight line')
    parser.add_argument('--out', metavar='FILE',
                        help='write the shaped trajectory (.yaml, or .csv) as controller points')
    parser.add_argument('--plant-scale', type=float, default=1.0, metavar='F',
                        help="the residuals' plant: the joints' modes with their frequencies "
                             'x F (default 1: the model the chain cancels)')
    parser.add_argument('--plot', metavar='FILE.png', help='draw input and output')
    parser.add_argument('--json', action='store_true', help='the summary as JSON')


def _states(text: Optional[str], trajectory: JointTrajectory,
            joints: Sequence[JointModel]) -> Optional[List[tuple]]:
    """--start as (p, 0, 0) per joint, in the joints' order."""
    if text is None:
        return None
    try:
        positions = [float(value) for value in text.split(',')]
    except ValueError:
        raise UsageError(f'--start must be numbers separated by commas, got {text!r}') from None
    if len(positions) != len(trajectory.joint_names):
        raise UsageError(f'--start has {len(positions)} positions for '
                         f'{len(trajectory.joint_names)} joints')
    where = dict(zip(trajectory.joint_names, positions))
    return [(where[joint.name], 0.0, 0.0) for joint in joints]


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Shape INPUT, print the summary, write --out and --plot."""
    check_positive('--plant-scale', args.plant_scale)
    trajectory = read_trajectory(args.input)
    path = Path(args.joints) if args.joints else config_path('small_arm.yaml')
    try:
        arm = load_arm(str(path))
    except (OSError, KeyError, TypeError) as error:
        raise UsageError(f'cannot read the joints of {path}: {error}') from None
    joints = [JointModel(*row) for row in arm if row[0] in trajectory.joint_names]
    if len(joints) != len(set(trajectory.joint_names)):
        unknown = sorted(set(trajectory.joint_names) - {joint.name for joint in joints})
        raise UsageError(f'{path} does not describe joints {", ".join(unknown)}')
    try:
        shaped = shape_trajectory(trajectory, joints, args.method,
                                  _states(args.start, trajectory, joints),
                                  common_chain=args.chain == 'common')
    except TrajectoryRefused as refusal:
        raise RuntimeError(f'refused: {refusal.reason}') from None
    points = shaped.controller_points()
    if args.out:
        write_points(points, shaped.joint_names, args.out)
    if args.plot:
        plot(shaped, args.plot)
    figures = summary(shaped, points, args.plant_scale)
    if args.json:
        json.dump(figures, out, indent=1)
        out.write('\n')
    else:
        out.write(format_summary(figures))
