"""`vibration-shaping identify` end to end, on a run recorded as the demo records it."""
import json
import math

from node_harness import CONFIG
import numpy as np
import pytest
from recordings import simulated_run
from vibration_shaping_ros import cli
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import Mode

pytest.importorskip('rosbags')
pytest.importorskip('vibration_shaping_ros.core.identification')

NAMES = ['shoulder_pan', 'shoulder_lift']
# the simulated plant of config/small_arm.yaml (its flexible_axis_sim section)
MODES = {'shoulder_pan': (Mode(3.1, 0.045),),
         'shoulder_lift': (Mode(2.4, 0.025), Mode(10.2, 0.07))}
GOALS = ((0.3, 0.8), (3.6, 0.0))  # two moves, each followed by a free decay of ~3 s
ACCELERATION = '/flexible_axis_sim/load_acceleration'


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp('run') / 'bag'
    simulated_run(path, NAMES, [FlexibleAxis.from_modes(MODES[n]) for n in NAMES], GOALS,
                  end=6.9)
    return path


def identify(capsys, *argv):
    status = cli.main(['identify', *map(str, argv)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def check_modes(found, expected, frequency_rtol, damping_rtol):
    assert len(found) == len(expected)
    for mode, truth in zip(found, expected):
        assert mode['frequency_hz'] == pytest.approx(truth.frequency_hz, rel=frequency_rtol)
        assert mode['damping_ratio'] == pytest.approx(truth.damping, rel=damping_rtol)


def test_json_yaml_and_plot_from_a_recorded_run(run, capsys, tmp_path, rclpy_context):
    yaml_path, png = tmp_path / 'modes.yaml', tmp_path / 'plot' / 'modes.png'
    status, out, err = identify(capsys, run, '--band', '1:40', '--json', '--write-yaml',
                                yaml_path, '--plot', png)
    assert status == 0, err
    document = json.loads(out)
    assert list(document) == ['joints'] and list(document['joints']) == NAMES
    for name, result in document['joints'].items():
        assert set(result) == {'modes', 'windows', 'snr_db'}
        assert result['windows'] == 2 and result['snr_db'] > 30.0
        for mode in result['modes']:
            assert list(mode) == ['frequency_hz', 'damping_ratio', 'share', 'frequency_std_hz',
                                  'damping_std']
            assert all(isinstance(value, float) for value in mode.values())
        frequencies = [mode['frequency_hz'] for mode in result['modes']]
        assert frequencies == sorted(frequencies)
    # the deflection shows the pan's mode and the lift's first one (its second, 10 Hz and
    # 7 % damped, is a tiny share of the deflection: found or not)
    check_modes(document['joints']['shoulder_pan']['modes'], MODES['shoulder_pan'], 0.01, 0.1)
    check_modes(document['joints']['shoulder_lift']['modes'][:1], MODES['shoulder_lift'][:1],
                0.01, 0.1)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    # the fragment is taken by the nodes' parameter parsing, after the robot's own file
    text = yaml_path.read_text()
    assert '/**:' in text and 'frequencies_hz' in text
    from vibration_shaping_ros.nodes.trajectory_generator import TrajectoryGenerator

    node = TrajectoryGenerator(context=rclpy_context, cli_args=[
        '--ros-args', '--params-file', str(CONFIG), '--params-file', str(yaml_path)])
    try:
        for name, result in document['joints'].items():
            modes = node.config.joint(name).modes
            assert [m.frequency_hz for m in modes] == pytest.approx(
                [m['frequency_hz'] for m in result['modes']], rel=1e-5)
            assert [m.damping for m in modes] == pytest.approx(
                [m['damping_ratio'] for m in result['modes']], rel=1e-5)
        assert node.config.joint('elbow').modes == (Mode(6.5, 0.05),)  # untouched
    finally:
        node.destroy_node()


def test_acceleration_signal_and_the_table(run, capsys):
    status, out, err = identify(capsys, run, '--topic', ACCELERATION, '--signal',
                                'acceleration', '--joint', 'shoulder_lift', '--band', '1:40')
    assert status == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ['joint', 'mode', 'frequency', 'Hz', '+-std', 'damping',
                                '+-std', 'share', 'windows', 'SNR', 'dB']
    rows = [line.split() for line in lines[1:]]
    # an accelerometer sees the 10 Hz mode w^2 times stronger: both modes come out
    assert [row[0] for row in rows] == ['shoulder_lift'] * 2
    for row, truth in zip(rows, MODES['shoulder_lift']):
        assert float(row[2]) == pytest.approx(truth.frequency_hz, rel=0.01)
        assert float(row[4]) == pytest.approx(truth.damping, rel=0.15)
        assert row[7] == '2'


def write_csv(path, times, columns):
    lines = ['t,' + ','.join(columns)]
    lines += [','.join(repr(float(v)) for v in row)
              for row in np.column_stack([times] + list(columns.values()))]
    path.write_text('\n'.join(lines) + '\n')


def test_csv_whole_record_from_t0(capsys, tmp_path):
    """A CSV has no setpoints: the record from --from is one window."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 4.0, 2e-3)
    mode = Mode(5.0, 0.03)
    decay = 1e-3 * np.exp(-mode.decay_rate * t) * np.cos(mode.damped_omega * t + 0.4)
    forced = np.where(t < 1.0, 1e-3 * np.sin(2 * math.pi * 1.3 * t), decay)  # not a decay
    path = tmp_path / 'decay.csv'
    write_csv(path, t, {'axis': forced + 1e-6 * rng.standard_normal(len(t))})
    status, out, err = identify(capsys, path, '--from', '1.0', '--band', '1:50', '--json')
    assert status == 0, err
    result = json.loads(out)['joints']['axis']
    assert result['windows'] == 1
    check_modes(result['modes'], [mode], 0.005, 0.05)


def test_bad_arguments_exit_2_with_one_line(run, capsys, tmp_path):
    cases = [(['--band', '5:1'], 'FMIN < FMAX'), (['--band', 'x'], 'FMIN:FMAX'),
             (['--max-modes', '0'], '--max-modes'), (['--from', '-1'], '--from'),
             (['--signal', 'velocity'], 'invalid choice'),
             (['--joint', 'gripper'], 'unknown joint(s) gripper'),
             (['--topic', '/nope'], 'no topic /nope')]
    for extra, message in cases:
        status, out, err = identify(capsys, run, *extra)
        assert status == 2 and out == '', (extra, err)
        assert len(err.strip().splitlines()) == 1 and message in err, (extra, err)
    status, _, err = identify(capsys, tmp_path / 'missing.mcap')
    assert status == 2 and 'no such file' in err and len(err.strip().splitlines()) == 1


def test_refusals_exit_1_naming_the_joint(run, capsys, tmp_path):
    # windows of ~3 s are too short for a band starting at 0.5 Hz (4 s needed)
    status, out, err = identify(capsys, run, '--band', '0.5:40', '--joint', 'shoulder_pan')
    assert status == 1 and out == ''
    assert err.count('\n') == 1 and 'joint shoulder_pan: no free-decay window long enough' in err
    # noise only: no decaying mode
    t = np.arange(0.0, 3.0, 1e-3)
    path = tmp_path / 'noise.csv'
    write_csv(path, t, {'wrist': np.random.default_rng(2).standard_normal(len(t))})
    status, out, err = identify(capsys, path, '--band', '2:50')
    assert status == 1 and out == '' and err.count('\n') == 1
    assert err.startswith('vibration-shaping: joint wrist: ')
