"""Tests of the identification benchmark's pieces (tools/identification_benchmark.py)."""
import json
import math

import numpy as np
import pytest

from vibration_shaping_ros import cli
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import Mode
from vibration_shaping_ros.tools import identification_benchmark as bench


def test_crb_of_an_undamped_tone_is_rife_and_boorstyn():
    """
    Tone with unknown A, phi, f in white noise: the classical bound.

    Kay, Fundamentals of Statistical Signal Processing I, 1993, example 3.14:
    var(w) >= 12 / (eta N (N^2 - 1)) rad^2/sample^2 with eta = A^2 / (2 sigma^2); the unknown
    decay rate (s = 0) is orthogonal to w.
    """
    n, dt, sigma, amp = 3000, 1e-3, 0.05, 2.0
    tau = np.arange(n) * dt
    f_std, _ = bench.crb_std([(tau, np.array([amp]), np.array([0.4]))], np.array([0.0]),
                             np.array([2 * math.pi * 10.0]), [sigma])
    omega_var = 24 * sigma ** 2 / (amp ** 2 * dt ** 2 * n * (n * n - 1))
    assert f_std[0] == pytest.approx(math.sqrt(omega_var) / (2 * math.pi), rel=1e-2)


def test_acceleration_is_the_second_derivative_of_the_deflection():
    modes = (Mode(3.0, 0.05), Mode(11.0, 0.02))
    axis = FlexibleAxis.from_modes(modes)
    state = bench.modal_state(modes, [1.0, 0.4], [0.3, -1.2])
    tau = np.linspace(0.0, 1.0, 200001)
    pos = bench.free_decay(axis, state, tau, 'position')
    acc = bench.free_decay(axis, state, tau, 'acceleration')
    numeric = np.gradient(np.gradient(pos, tau), tau)
    inner = slice(10, -10)
    assert np.max(np.abs(acc[inner] - numeric[inner])) < 1e-5 * np.max(np.abs(acc))
    amps = bench.signal_amplitudes(axis, state, 'acceleration')
    assert amps == pytest.approx([1.0 * modes[0].omega ** 2, 0.4 * modes[1].omega ** 2])
    phases = bench._signal_phases(axis, state, 'position')
    assert phases == pytest.approx([0.3, -1.2])


def test_baselines_on_clean_decays():
    mode = Mode(5.0, 0.05)
    axis = FlexibleAxis.from_modes([mode])
    state = bench.modal_state([mode], [1.0], [0.0])
    tau = np.arange(30000) / 1000.0                      # z f T = 7.5: a long record
    values = bench.free_decay(axis, state, tau, 'position')
    f, z = bench.fft_half_power(tau, values, 5.0)
    assert f == pytest.approx(mode.damped_omega / (2 * math.pi), rel=5e-3)
    assert z == pytest.approx(0.05, rel=0.05)
    f, z = bench.log_decrement(tau, values, 5.0)
    assert f == pytest.approx(mode.damped_omega / (2 * math.pi), rel=1e-3)
    assert z == pytest.approx(0.05, rel=0.02)
    # a short record of a lightly damped mode: the half-power band is the record's, not z's
    light = Mode(1.0, 0.005)
    short = bench.free_decay(FlexibleAxis.from_modes([light]),
                             bench.modal_state([light], [1.0], [0.0]), tau[:3000], 'position')
    assert bench.fft_half_power(tau[:3000], short, 1.0)[1] > 10 * light.damping


def test_jittered_times_are_increasing_and_near_nominal():
    tau = bench.jittered_times(np.random.default_rng(0))
    assert tau[0] == 0.0 and np.all(np.diff(tau) > 0.0)
    assert np.max(np.abs(tau - np.arange(len(tau)) / bench.RATE_HZ)) <= 0.4 / bench.RATE_HZ


def untimed(report):
    """Return the report without its run times."""
    out = {key: value for key, value in report.items() if key != 'elapsed_s'}
    out['cases'] = [{key: value for key, value in case.items()
                     if key != 'seconds_per_identify'} for case in report['cases']]
    return out


def test_a_small_run_reports_every_section(monkeypatch, capsys):
    monkeypatch.setattr(bench, 'CASES', (bench.Case('10 Hz', (Mode(10.0, 0.02),), (1.0,)),
                                         bench.CASES[-1]))
    monkeypatch.setattr(bench, 'EFFICIENCY_MODES', (Mode(10.0, 0.02),))
    monkeypatch.setattr(bench, 'SNRS', (30.0,))
    monkeypatch.setattr(bench, 'QUICK_TRIALS', 2)
    monkeypatch.setattr(bench, 'QUICK_EFFICIENCY_TRIALS', 4)
    monkeypatch.setattr(bench, 'QUICK_BOOTSTRAP_TRIALS', 2)
    report = bench.run(quick=True, seed=1)
    assert untimed(report) == untimed(bench.run(quick=True, seed=1))
    assert [c['verdict'] for c in report['cases']] == ['PASS', 'PASS']
    row = report['efficiency'][0]
    assert row['trials'] == 4 and not row['refusals']
    assert 0.2 < row['ours']['frequency_rms_over_crb'] < 5.0
    text = bench.format_report(report)
    for line in ('1. Cases', '2. Efficiency', '3. Baselines', 'Accuracy targets (section 1): '
                 'met in 2 of 2 cases.', 'Efficiency target'):
        assert line in text
    json.dumps(bench._json_ready(report), allow_nan=False)
    # the command line runs the same report
    assert cli.main(['identification-benchmark', '--quick', '--json', '--seed', '1']) == 0
    assert untimed(json.loads(capsys.readouterr().out)) == untimed(bench._json_ready(report))
