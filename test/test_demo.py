"""Smoke test of the demo (scripts/demo.sh runs `python -m vibration_shaping_ros.tools.demo`)."""
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'vibration_shaping_ros'


def demo_environment():
    """Return the environment in which the demo finds the installed nodes, or skip."""
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    install = ROOT / '.ws' / 'install' / PACKAGE
    paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    marker = Path('share') / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    if not any((Path(p) / marker).is_file() for p in paths):
        if not (install / marker).is_file():
            pytest.skip('no colcon install of the package (run scripts/setup_env.sh)')
        paths.insert(0, str(install))
        site = [str(p) for p in sorted(install.glob('lib/python*/site-packages'))]
        env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(paths)
    return env


def test_demo_quick(tmp_path, ros_domain_id):
    pytest.importorskip('matplotlib')
    output = tmp_path / 'out'
    process = subprocess.Popen(
        [sys.executable, '-m', 'vibration_shaping_ros.tools.demo', '--quick', '--output-dir',
         str(output), '--domain-id', str(ros_domain_id)],
        cwd=ROOT, env=demo_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, start_new_session=True)
    try:
        text, _ = process.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # the demo and the nodes it started
        text, _ = process.communicate()
        pytest.fail(f'the demo did not finish in 150 s:\n{text}')
    assert process.returncode == 0, text
    assert 'Traceback' not in text, text
    lines = text.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith('profile'))
    rows = {line.split()[0]: line.split() for line in lines[header + 2:header + 4]}
    assert set(rows) == {'ruckig', 'ruckig+zvd'}, text
    for row in rows.values():
        duration, residual = float(row[1]), float(row[2])
        assert 0.3 < duration < 3.0 and 0.0 <= residual < 100.0, text
    # the shaped move leaves far less vibration than the plain one
    assert float(rows['ruckig+zvd'][2]) < 0.1 * float(rows['ruckig'][2]), text
    # the tune step: the elbow's plant far off the model, tuned, verified, close to the exact plan
    assert 'tune: verified: the new parameters stay' in text, text
    tuned = next(line for line in lines if line.startswith('demo: tune: elbow: settle'))
    assert abs(float(tuned.rsplit('(', 1)[1].split('%')[0])) < 5.0, tuned
    assert (output / 'tune.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert text.count('stopped cleanly (SIGINT, exit 0)') == 2, text
    png = output / 'deflection.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert (output / '.gitignore').read_text().strip().endswith('*')
    check_recording(output / 'demo.mcap', text)


def check_recording(path, text):
    """demo.mcap holds every message the demo received, readable by an independent reader."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from vibration_shaping_ros.tools.recording import read_recording

    line = next(line for line in text.splitlines() if line.startswith('demo: recorded '))
    received = {}
    for item in line.split(': ', 2)[2].split(', '):
        topic, count = item.rsplit(' ', 1)
        received[topic] = int(count)
    assert len(received) == 7 and all(count > 0 for count in received.values()), line
    # one goal per profile, and the tune step's move before and after; its two excitations
    assert received['/trajectory_generator/goal'] == 2 + 2
    assert received['/trajectory_generator/excitation_goal'] == 2
    assert received['/flexible_axis_sim/deflection'] > 1000  # 1 kHz for several seconds
    decoded = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for _, channel, message, ros_message in reader.iter_decoded_messages():
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
            if channel.topic == '/flexible_axis_sim/deflection':
                assert len(ros_message.name) == 4 and len(ros_message.position) == 4
        statistics = reader.get_summary().statistics
    assert decoded == received
    assert statistics.message_count == sum(received.values())
    recording = read_recording(path)  # the package's reader (rosbags)
    assert len(recording.signals) == 4 and set(recording.setpoints) == set(recording.signals)
    assert len(next(iter(recording.signals.values())).times) == received[
        '/flexible_axis_sim/deflection']
