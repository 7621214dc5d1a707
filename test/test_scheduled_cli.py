"""`plan` and `compare` with --frequency-scale and --plant-frequency-scale."""
import contextlib
import io
import json

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.metrics import evaluate_motion
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis
from vibration_shaping_ros.core.scheduled_planning import ScheduledPlanner

MOVE = ['--goal', '1', '--vmax', '1', '--amax', '3', '--jmax', '30', '--mode', '3:0.02']


def run(argv):
    """Return (status, stdout) of the command line."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(argv)
    return status, out.getvalue()


def test_plan_with_a_schedule():
    status, text = run(['plan', *MOVE, '--frequency-scale', '0:1,1:0.6', '--method',
                        'ruckig+zv@edges', '--json'])
    assert status == 0
    summary = json.loads(text)
    assert summary['method'] == 'ruckig+zv@edges' and summary['limits_ok']
    expected = ScheduledPlanner('ruckig+zv@edges', JointLimits(1.0, 3.0, 30.0),
                                (Mode(3.0, 0.02),), FrequencySchedule([0, 1], [1, 0.6]))
    assert summary['duration_s'] == expected.plan(0.0, 1.0).duration
    assert summary['data'][-1][1:] == [1.0, 0.0, 0.0, 0.0]


def test_compare_plant_follows_its_own_schedule():
    status, text = run(['compare', *MOVE, '--frequency-scale', '0:1,1:0.6',
                        '--plant-frequency-scale', '0:1,1:0.7', '--methods',
                        'ruckig+zvd@end,ruckig+zv@edges', '--json'])
    assert status == 0
    rows = {row['method']: row for row in json.loads(text)}
    limits, modes = JointLimits(1.0, 3.0, 30.0), (Mode(3.0, 0.02),)
    design = FrequencySchedule([0, 1], [1, 0.6])
    motion = ScheduledPlanner('ruckig+zv@edges', limits, modes, design).plan(0.0, 1.0)
    plant = ScheduledAxis(modes, FrequencySchedule([0, 1], [1, 0.7])).along(1.0)
    report = evaluate_motion(plant, motion, 1e-4, None, limits)
    assert rows['ruckig+zv@edges']['settle_time_s'] == report.settle_time_s
    assert rows['ruckig+zv@edges']['residual_m'] == report.residual_m


def test_bad_schedules_are_usage_errors():
    for scale in ('1:1,0:2', '0:0', 'x'):
        assert run(['plan', *MOVE, '--frequency-scale', scale])[0] == 2
    assert run(['plan', *MOVE, '--method', 'quintic@edges'])[0] == 2
