"""The settle-time benchmark: the case list, the report and the CLI, on a few cases."""
import contextlib
import io
import json
import math

import numpy as np
import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import residual_amplitude
from vibration_shaping_ros.tools import benchmark


@pytest.fixture(scope='module')
def cases():
    return benchmark.load_cases()


def test_case_list_is_in_the_documented_ranges(cases):
    assert len(cases.cases) >= 27
    assert cases.uncertainty == pytest.approx(0.1)
    frequencies = [case.mode.frequency_hz for case in cases.cases]
    dampings = [case.mode.damping for case in cases.cases]
    assert min(frequencies) == pytest.approx(1.5) and max(frequencies) == pytest.approx(20.0)
    assert min(dampings) == pytest.approx(0.01) and max(dampings) == pytest.approx(0.2)
    assert all(case.tolerance == pytest.approx(1e-4) for case in cases.cases)
    assert len({case.name for case in cases.cases}) == len(cases.cases)
    assert len({(case.distance, case.limits) for case in cases.cases}) >= 10
    for case in cases.cases:
        residual, ratio = benchmark.ruckig_residual(case)
        assert ratio >= benchmark.ACCIDENT_RATIO, case.name     # no accidental cancellation
        assert residual >= benchmark.MIN_RESIDUAL * case.tolerance, case.name


def test_ruckig_residual_closed_form_matches_the_simulation(cases):
    case = cases.cases[0]
    undamped = Mode(case.mode.frequency_hz, 0.0)
    motion = MotionPlanner('ruckig', case.limits).plan(0.0, case.distance)
    simulated = residual_amplitude(FlexibleAxis.from_modes([undamped]), motion)
    residual, _ = benchmark.ruckig_residual(case)
    assert simulated == pytest.approx(residual, rel=1e-4)


def test_report_on_two_cases(cases):
    methods = ('ruckig', 'ruckig+zv', 'damped_jerk', 'trapezoid+zv', 'auto')
    report = benchmark.run(cases, methods, limit=2)
    assert len(report['cases']) == 2 and set(report['summary']) == set(methods)
    for case in report['cases']:
        for key in ('name', 'frequency_hz', 'damping', 'ruckig_duration_s', 'ruckig_residual',
                    'ruckig_sinc_ratio', 'methods'):
            assert key in case
        for method, row in case['methods'].items():
            for key in ('duration_s', 'settle_s', 'robust_settle_s', 'ratio', 'robust_ratio',
                        'limits_ok', 'plan_s'):
                assert key in row
            assert row['robust_ratio'] > 0.0
            if row['limits_ok']:       # nothing within the limits beats time-optimal ruckig
                assert row['ratio'] >= 1.0 - 1e-9, (case['name'], method)
            assert row['settle_s'] >= row['duration_s'] - 1e-12
        assert case['methods']['ruckig']['ratio'] > 1.0       # it rings after arriving
        assert not case['methods']['trapezoid+zv']['limits_ok']   # unbounded jerk
        assert case['methods']['auto']['limits_ok']
        assert case['methods']['auto']['description'].startswith('auto: ')
    summary = report['summary']
    assert summary['auto']['ratio'] <= summary['ruckig+zv']['ratio'] + 1e-9
    assert summary['auto']['robust_ratio'] <= summary['ruckig+zv']['robust_ratio'] + 1e-9
    assert math.isclose(summary['ruckig']['ratio'], benchmark.geometric_mean(
        [c['methods']['ruckig']['ratio'] for c in report['cases']]))
    text = benchmark.format_report(report)
    assert 'Geometric means over 2 cases' in text and 'auto' in text
    json.dumps(report)


def test_geometric_mean():
    assert benchmark.geometric_mean([1.0, 4.0]) == pytest.approx(2.0)
    assert benchmark.geometric_mean([1.0, math.inf]) == math.inf
    assert benchmark.geometric_mean(np.array([3.0])) == pytest.approx(3.0)


def test_cli_benchmark_json_and_errors(tmp_path):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        status = main(['benchmark', '--json', '--limit', '1', '--methods', 'ruckig,ruckig+zvd'])
    assert status == 0
    report = json.loads(out.getvalue())
    assert list(report['summary']) == ['ruckig', 'ruckig+zvd']
    custom = tmp_path / 'cases.json'
    custom.write_text(json.dumps({'tolerance': 2e-4, 'uncertainty': 0.05, 'cases': [
        {'name': 'one', 'distance': 0.3, 'max_velocity': 1.5, 'max_acceleration': 4.0,
         'max_jerk': 40.0, 'frequency_hz': 3.2, 'damping': 0.04}]}))
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(['benchmark', '--cases', str(custom), '--methods', 'ruckig+zv']) == 0
    assert 'Geometric means over 1 cases' in out.getvalue()
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        assert main(['benchmark', '--cases', str(tmp_path / 'missing.yaml')]) == 2
        assert main(['benchmark', '--methods', 'ruckig+nope']) == 2
        assert main(['benchmark', '--limit', '0']) == 2
    lines = errors.getvalue().strip().splitlines()
    assert len(lines) == 3 and all(line.startswith('vibration-shaping: error:') for line in lines)
