"""Tests of `vibration-shaping synchronization` (tools/synchronization.py)."""
import json

from node_harness import CONFIG

from vibration_shaping_ros import cli


def test_phase_keeps_the_line_and_cancels_every_mode(capsys, tmp_path):
    figure = tmp_path / 'paths.png'
    assert cli.main(['synchronization', '--params', str(CONFIG), '--json',
                     '--plot', str(figure)]) == 0
    rows = {row['synchronization']: row for row in json.loads(capsys.readouterr().out)}
    assert list(rows) == ['none', 'time', 'phase']
    assert rows['none']['path_deviation'] > rows['time']['path_deviation'] > 1e-3
    assert rows['phase']['path_deviation'] < 1e-12
    # each joint's own modes are cancelled every way; every mode of the arm only by phase
    assert all(row['residual_own_modes'] < 1e-10 for row in rows.values())
    assert rows['none']['residual_every_mode'] > 1e-3
    assert rows['phase']['residual_every_mode'] < 1e-9 * rows['none']['residual_every_mode']
    # time ends with the slowest joint; phase, holding every mode, later
    assert rows['time']['duration_s'] == rows['none']['duration_s']
    assert rows['phase']['duration_s'] > rows['time']['duration_s']
    assert figure.stat().st_size > 10_000


def test_the_table(capsys):
    assert cli.main(['synchronization', '--params', str(CONFIG)]) == 0
    text = capsys.readouterr().out
    assert 'path deviation' in text and text.count('\n') == 5
