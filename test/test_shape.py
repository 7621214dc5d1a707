"""`vibration-shaping shape` end to end: files in, the summary and the shaped trajectory out."""
import json
from pathlib import Path

import numpy as np
import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.core.shaped_motion import LIMIT_TOLERANCE
from vibration_shaping_ros.core.trajectory_shaping import (
    JointModel, shape_trajectory, trajectory_references, validate_trajectory)
from vibration_shaping_ros.tools.jtc_points import load_arm
from vibration_shaping_ros.tools.shape import read_trajectory

CONFIG = Path(__file__).resolve().parents[1] / 'config'
EXAMPLE = str(CONFIG / 'example_trajectory.yaml')
ARM = str(CONFIG / 'small_arm.yaml')


def test_the_example_is_shaped_within_the_limits_and_written_as_controller_points(
        tmp_path, capsys):
    out = tmp_path / 'shaped.yaml'
    assert main(['shape', EXAMPLE, '--joints', ARM, '--json', '--out', str(out),
                 '--plot', str(tmp_path / 'shape.png')]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures['method'] == 'damped_jerk+zv' and figures['chain'] == 'common'
    assert 0.0 < figures['path_deviation'] < 0.1
    assert figures['output_duration_s'] > figures['input_duration_s']
    for row in figures['joints']:
        assert row['input_jerk_of_limit'] > 1.0  # the plan breaks the jerk limit ...
        for kind in ('velocity', 'acceleration', 'jerk'):  # ... the shaped motion does not
            assert row[f'{kind}_of_limit'] <= 1.0 + LIMIT_TOLERANCE
        assert row['residual_pct'] < 1e-6
    assert (tmp_path / 'shape.png').stat().st_size > 10_000
    # the written points: a valid trajectory whose controller interpolation is the motion
    joints = [JointModel(*row) for row in load_arm(ARM)]
    shaped = read_trajectory(str(out))
    assert len(shaped.points) == figures['points']
    assert validate_trajectory(shaped, joints) is None
    given = read_trajectory(EXAMPLE)
    names = [joint.name for joint in joints]
    executed = trajectory_references(shaped, names)
    start = trajectory_references(given, names)
    times = np.linspace(0.0, figures['output_duration_s'], 3001)
    for run, first in zip(executed, start):
        assert run.first_position == pytest.approx(first.first_position, abs=1e-12)
        assert run.final_position == pytest.approx(first.final_position, abs=1e-9)
    # the same motion as shaping in the library (interpolated within 1e-7 of the range)
    motions = shape_trajectory(given, joints).motions
    for run, motion in zip(executed, motions):
        span = np.ptp(motion.evaluate(times)[0])
        assert np.max(np.abs(run.evaluate(times) - motion.evaluate(times)[0])) < 1e-7 * span


def _write_csv(path, rows, header):
    lines = [','.join(header)] + [','.join(repr(x) for x in row) for row in rows]
    path.write_text('\n'.join(lines) + '\n')


def test_a_csv_trajectory_with_a_start_elsewhere_is_joined_and_written_as_csv(
        tmp_path, capsys):
    given = tmp_path / 'in.csv'
    header = ['time', 'elbow', 'wrist', 'elbow.velocity', 'wrist.velocity',
              'elbow.acceleration', 'wrist.acceleration']
    _write_csv(given, [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                       [0.4, 0.3, 0.2, 1.0, 0.5, 0.0, 0.0],
                       [0.9, 0.6, 0.1, 0.0, 0.0, 0.0, 0.0]], header)
    out = tmp_path / 'out.csv'
    assert main(['shape', str(given), '--joints', ARM, '--method', 'ruckig+zvd',
                 '--start', '0.2,-0.1', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'time_scale' in text and 'path_deviation' in text
    transition = float(text.split('transition_s')[1].split()[0])
    assert transition > 0.0
    written = read_trajectory(str(out))
    assert written.joint_names == ('elbow', 'wrist')
    assert written.points[0].positions == pytest.approx((0.2, -0.1), abs=1e-12)
    assert written.points[-1].positions == pytest.approx((0.6, 0.1), abs=1e-9)
    assert len(written.points[0].accelerations) == 2


@pytest.mark.parametrize('rows, words, status', [
    ([[0.0, 0.0], [0.5, 0.3], [1.0, 0.1]], 'positions only', 1),    # the JTC's straight lines
    ([[0.0, 0.0], [0.5, 0.3], [0.4, 0.1]], 'strictly increasing', 1),
    ([[0.0, 'x']], 'not all numbers', 2),
])
def test_refusals_and_bad_files_exit_with_a_reason(tmp_path, capsys, rows, words, status):
    given = tmp_path / 'in.csv'
    given.write_text('time,elbow\n' + '\n'.join(','.join(str(x) for x in row)
                                                for row in rows) + '\n')
    assert main(['shape', str(given), '--joints', ARM]) == status
    assert words in capsys.readouterr().err


def test_a_joint_the_parameter_file_does_not_describe_is_a_usage_error(tmp_path, capsys):
    given = tmp_path / 'in.yaml'
    given.write_text('joint_names: [elbow, gripper]\npoints:\n'
                     '- {time_from_start: 0.0, positions: [0.0, 0.0]}\n')
    assert main(['shape', str(given), '--joints', ARM]) == 2
    assert 'gripper' in capsys.readouterr().err
