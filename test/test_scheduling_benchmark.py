"""The scheduling benchmark: its cases, one short run, the targets and the CLI."""
import contextlib
import io
import math

import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.tools import scheduling_benchmark as bench


def test_the_case_list_covers_the_issue():
    cases, _ = bench.load_cases()
    assert len(cases) >= 24
    changes = [case.change for case in cases]
    assert min(changes) < 0.05 and max(changes) >= 0.5
    assert sum(change >= 0.2 for change in changes) >= 8
    assert {case.name.split('-')[0] for case in cases} >= {'crane', 'gantry', 'arm'}
    assert any(case.scheduling is not None for case in cases)
    # a gantry's mode dips mid-span: not monotone, the ends equal
    gantry = next(case for case in cases if case.name == 'gantry-4')
    assert gantry.schedule.factor_at(0.5)[0] < gantry.schedule.factor_at(1.0)[0]


def test_a_short_run_and_its_report():
    cases, _ = bench.load_cases()
    chosen = [case for case in cases if case.name in ('fast-1', 'arm-2')]
    methods = ['ruckig', 'ruckig+zvd@end', 'ruckig+zv@edges']
    report = bench.run(chosen, methods)
    rows = {row['name']: row for row in report['cases']}
    fast = rows['fast-1']['methods']
    assert fast['ruckig+zv@edges']['ratio'] < fast['ruckig+zvd@end']['ratio']
    assert all(row['methods'][m]['limits_ok'] for row in report['cases'] for m in methods)
    assert all(row['methods'][m]['ratio'] >= 1.0 for row in report['cases'] for m in methods)
    text = bench.format_report(report)
    assert 'Target, every limit held by every method: met' in text
    assert 'fast-1' in text and 'Geometric means' in text


def test_the_targets_compare_the_right_means():
    def row(change, ratios, ok=True):
        return {'name': f'c{change}', 'change': change,
                'methods': {m: {'ratio': r, 'limits_ok': ok} for m, r in ratios.items()}}

    methods = ['ruckig+zvd@end', 'ruckig+zvd@start', 'today_auto', 'auto']
    results = [row(0.3, {'ruckig+zvd@end': 4.0, 'ruckig+zvd@start': 9.0, 'today_auto': 5.0,
                         'auto': 1.9}),
               row(0.02, {'ruckig+zvd@end': 1.2, 'ruckig+zvd@start': 1.2, 'today_auto': 1.1,
                          'auto': 1.1})]
    targets = bench.summarize(results, methods)['targets']
    assert targets['large']['met'] and targets['large']['best_fixed'] == 'ruckig+zvd@end'
    assert targets['large']['gain'] == pytest.approx(4.0 / 1.9)
    assert targets['small']['met'] and targets['limits']['met']
    results[0]['methods']['auto']['ratio'] = 2.1
    results[1]['methods']['auto']['ratio'] = 1.2
    results[1]['methods']['ruckig+zvd@end']['limits_ok'] = False
    targets = bench.summarize(results, methods)['targets']
    assert not targets['large']['met'] and not targets['small']['met']
    assert targets['limits']['broken'] == [('c0.02', 'ruckig+zvd@end')]
    assert math.isnan(bench.summarize(results, methods)['5 to 20 %']['ratios']['auto'])


def test_cli_runs_one_case():
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(['scheduling-benchmark', '--limit', '1', '--methods', 'ruckig']) == 0
    assert 'crane-1' in out.getvalue()
