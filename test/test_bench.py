"""
Smoke test of `vibration-shaping bench --quick --json` (core only, no --ros).

A benchmark, not a timed test: only the shape of the report is checked (every figure present
and positive), never a timing.
"""
import json
import math
import os

import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.tools import bench


def positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def check_stats(figures, where):
    assert figures['n'] >= 1, where
    for key in ('median_s', 'p99_s', 'mean_s', 'min_s', 'max_s'):
        assert positive(figures[key]), f'{where}: {key} = {figures.get(key)!r}'
    assert figures['min_s'] <= figures['median_s'] <= figures['max_s'], where
    assert figures['median_s'] <= figures['p99_s'] <= figures['max_s'], where


@pytest.fixture(scope='module')
def report():
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(['bench', '--quick', '--json'])
    assert status == 0
    return json.loads(out.getvalue())


def test_machine(report):
    machine = report['machine']
    assert report['mode'] == 'quick'
    assert machine['cpu_model']
    assert positive(machine['cores'])
    assert machine['python'] and machine['numpy']


def test_core_figures(report):
    core = report['core']
    for section in ('plan', 'sample', 'replan'):
        assert set(core[section]) == set(bench.PLAN_METHODS), section
        for method, figures in core[section].items():
            check_stats(figures, f'{section} {method}')
    for method in bench.PLAN_METHODS:
        check_stats(core['plan'][method]['per_joint'], f'plan per joint {method}')
        assert core['plan'][method]['per_joint']['n'] == 6 * core['plan'][method]['n']
        with_table = core['plan'][method]['with_table']
        check_stats(with_table, f'plan with the tables {method}')
        assert with_table['n'] == core['plan'][method]['n']
        assert with_table['min_s'] >= core['plan'][method]['min_s']
        check_stats(core['sample'][method]['at_rest'], f'sample at rest {method}')
    assert set(core['build']) == {bench.BUILD_METHOD}
    check_stats(core['build'][bench.BUILD_METHOD], 'build ~/planned_trajectory')
    assert core['build'][bench.BUILD_METHOD]['points'] >= 2
    simulator = core['simulator']
    check_stats(simulator, 'simulator')
    for key in ('simulated_s', 'wall_s', 'real_time_factor'):
        assert positive(simulator[key]), key
    assert simulator['joints'] == 6 and simulator['modes_per_joint'] == 3


def test_targets_and_no_ros(report):
    assert report['ros'] is None
    names = [row['name'] for row in report['targets']]
    # + the p99 of damped_jerk+zv, the ~/planned_trajectory build
    assert len(names) == 2 * len(bench.PLAN_METHODS) + 3
    for row in report['targets']:
        assert positive(row['value']) and positive(row['target']), row
        assert isinstance(row['met'], bool), row


def test_text_report(report):
    text = bench.format_report(report)
    assert 'machine:' in text and 'targets' in text
    for method in bench.PLAN_METHODS:
        assert f'plan goal, {method}' in text
    assert f'build ~/planned_trajectory (planner process), {bench.BUILD_METHOD}' in text


def test_params_file_for_the_node():
    yaml = pytest.importorskip('yaml')
    values = yaml.safe_load(bench.params_yaml('damped_jerk+zv'))['trajectory_generator'][
        'ros__parameters']
    assert 'stream_cpus' not in values and 'planner_cpus' not in values  # (not pinned)
    pinned = yaml.safe_load(bench.params_yaml('damped_jerk+zv', cpus=((0,), (1, 2))))[
        'trajectory_generator']['ros__parameters']
    assert (pinned['stream_cpus'], pinned['planner_cpus']) == ([0], [1, 2])
    stream, planner = bench.default_pinning()
    usable = sorted(os.sched_getaffinity(0))
    assert (stream, planner) == (((usable[0],), (usable[1],)) if len(usable) > 1 else ((), ()))
    assert values['rate_hz'] == 1000.0
    assert (values['profile'], values['shaper']) == ('damped_jerk', 'zv')
    assert len(values['joint_names']) == 6
    for name in values['joint_names']:
        joint = values['joints'][name]
        assert len(joint['frequencies_hz']) == len(joint['damping_ratios']) == 2
        assert all(isinstance(x, float) for x in joint['frequencies_hz'])


@pytest.mark.parametrize('arguments', [
    ['--seconds', '0'], ['--seconds', 'nan'], ['--goals', '0'], ['--method', 'nothing+zv'],
    ['--bogus'],
])
def test_bad_arguments_exit_2(arguments, capsys):
    assert main(['bench', *arguments]) == 2
    error = capsys.readouterr().err
    assert error.startswith('vibration-shaping: error:') and error.count('\n') == 1


def test_timer_grid_on_synthetic_stamps():
    """The stamp analysis of --ros finds a known drift, lateness and missed ticks."""
    np = pytest.importorskip('numpy')
    period = 1e-3
    rng = np.random.default_rng(0)
    ticks = np.arange(20000)
    times = ticks * period * (1 + 2e-6) + 3e-4 + rng.exponential(50e-6, ticks.size)
    late = rng.random(ticks.size) < 0.02
    times[late] += 0.7e-3
    kept = rng.random(ticks.size) > 0.01
    stamps = (1.7e18 + times[kept] * 1e9).astype(np.int64)
    grid = bench.timer_grid(stamps, period)
    assert grid['trend_s_per_s'] == pytest.approx(2e-6, abs=0.3e-6)
    assert grid['late_tick_share'] == pytest.approx(0.02, abs=0.005)
    assert grid['lateness_p50_s'] < 100e-6
    figures = bench._period_stats(stamps, stamps, period)
    assert figures['missed_ticks'] == pytest.approx(np.sum(~kept), abs=2)
    assert figures['achieved_rate_hz'] == pytest.approx(990, abs=3)
