"""Tests of `vibration-shaping jtc-points` (tools/jtc_points.py): uniform vs exact points."""
import json

from node_harness import CONFIG
import numpy as np

from vibration_shaping_ros import cli
from vibration_shaping_ros.core.controller_points import controller_points
from vibration_shaping_ros.tools import jtc_points


def test_the_measure_sees_the_uniform_grid_break_the_jerk_limit():
    """On one joint's jerk_limited move the uniform grid's quintics overshoot; the points don't."""
    arm = jtc_points.load_arm(str(CONFIG))
    schedules = jtc_points.schedules_of(arm, 'jerk_limited+none', 'none', False)
    limits = np.array([[j[1].max_velocity, j[1].max_acceleration, j[1].max_jerk]
                       for j in arm]).T
    before = jtc_points.executed(*jtc_points.uniform_points(schedules, 0.0), schedules, limits)
    points = controller_points(schedules, 0.0)
    states = np.stack([points.positions, points.velocities, points.accelerations])
    after = jtc_points.executed(points.times, states, schedules, limits)
    assert before['jerk_over'] > 0.05 and after['jerk_over'] < 1e-6
    assert after['position_error'] < 1e-7 and after['points'] < before['points'] / 10


def test_the_command_reports_every_case(capsys):
    assert cli.main(['jtc-points', '--params', str(CONFIG), '--json']) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 4 * len(jtc_points.METHODS) + 2 * len(jtc_points.PHASE_METHODS)
    assert sum(' phase' in row['case'] for row in rows) == 2 * len(jtc_points.PHASE_METHODS)
    for row in rows:
        assert row['after']['points'] < row['before']['points']
        assert row['after']['position_error'] < 1e-7
        assert row['after']['acceleration_over'] < 1e-6
