"""Tests of tools/recording.py: the readers on recordings made by other writers, the writer."""
import math

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from recordings import (JOINT_STATE, joint_state, JOINT_TRAJECTORY, NS, serialize, setpoint,
                        write_foreign_mcap, write_rosbag2)
from vibration_shaping_ros.tools.recording import (McapRecorder, offered_qos_yaml,
                                                   read_joint_signals, read_recording,
                                                   read_setpoints, RecordingError)
import yaml

pytest.importorskip('rosbags')
NAMES = ['shoulder', 'elbow']
START_NS = 1_734_567_890 * NS + 123_456_789
DEFLECTION = '/flexible_axis_sim/deflection'


def jitter_ns(k):
    return ((k * 7919) % 601 - 300) * 1000  # +-0.3 ms, deterministic


def example(count=400, zero_stamps=False):
    """Deflection at 1 kHz and setpoints at 500 Hz, jittered, as topic -> (type, messages)."""
    stamps = START_NS + np.arange(count) * 1_000_000 + np.array([jitter_ns(k)
                                                                 for k in range(count)])
    stamps[0] = START_NS
    values = np.column_stack([np.sin(0.01 * np.arange(count)), np.cos(0.02 * np.arange(count))])
    deflection = []
    for k, (time_ns, row) in enumerate(zip(stamps, values)):
        names, row = (NAMES[::-1], row[::-1]) if k % 3 == 1 else (NAMES, row)  # any order
        deflection.append((int(time_ns) + 2_000_000, joint_state(names, 0 if zero_stamps
                                                                 else time_ns, row)))
    deflection.append((deflection[5][0] + 1, deflection[5][1]))  # a repeated message
    deflection.sort(key=lambda item: item[0])
    setpoints = [(int(stamps[k]) + 1_000_000,
                  setpoint(NAMES, stamps[k], [0.001 * k, -0.002 * k], [0.5, -1.0], [0.0, 0.0]))
                 for k in range(0, count, 2)]
    other = [(START_NS + k, joint_state(['x'], START_NS + k, [1.0])) for k in range(3)]
    topics = {DEFLECTION: (JOINT_STATE, deflection), '/joint_trajectory':
              (JOINT_TRAJECTORY, setpoints), '/other': (JOINT_STATE, other)}
    return topics, stamps, values


def check_recording(recording, stamps, values, origin=START_NS):
    assert list(recording.signals) == NAMES
    assert recording.origin_ns == origin
    expected_t = (stamps - origin) / NS
    for j, name in enumerate(NAMES):
        times, signal = recording.signals[name]
        np.testing.assert_allclose(times, expected_t, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(signal, values[:, j])
    points = recording.setpoints
    assert set(points) == set(NAMES)
    np.testing.assert_allclose(points['elbow'].times, expected_t[::2], rtol=0, atol=1e-12)
    expected_p = -0.002 * np.arange(0, len(stamps), 2)
    np.testing.assert_array_equal(points['elbow'].positions, expected_p)
    assert np.all(points['elbow'].velocities == -1.0)
    assert np.all(points['shoulder'].accelerations == 0.0)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Write the example as rosbag2 folders (mcap, sqlite3) and a foreign bare .mcap."""
    root = tmp_path_factory.mktemp('bags')
    topics, stamps, values = example()
    paths = {}
    for storage in ('mcap', 'sqlite3'):
        write_rosbag2(root / storage, storage, topics)
        paths[storage] = root / storage
    write_foreign_mcap(root / 'foreign.mcap', topics)
    paths['foreign'] = root / 'foreign.mcap'
    return paths, stamps, values


@pytest.mark.parametrize('form', ['mcap', 'sqlite3', 'mcap file', 'db3 file', 'foreign'])
def test_readers_on_recordings_of_other_writers(bags, form):
    paths, stamps, values = bags
    if form == 'mcap file':  # the storage file of the folder, opened alone
        path = next(paths['mcap'].glob('*.mcap'))
    elif form == 'db3 file':
        path = next(paths['sqlite3'].glob('*.db3'))
    else:
        path = paths[form]
    assert (path / 'metadata.yaml').is_file() == (form in ('mcap', 'sqlite3'))
    recording = read_recording(path)
    check_recording(recording, stamps, values)
    assert recording.topics[DEFLECTION] == JOINT_STATE
    assert set(read_joint_signals(path)) == set(NAMES)
    assert set(read_setpoints(path)) == set(NAMES)
    assert list(read_joint_signals(path, '/other')) == ['x']


def test_metadata_is_jazzy_s(bags):
    paths, _, _ = bags
    for storage in ('mcap', 'sqlite3'):
        metadata = yaml.safe_load((paths[storage] / 'metadata.yaml').read_text())
        info = metadata['rosbag2_bagfile_information']
        assert info['version'] == 9 and info['storage_identifier'] == storage


def test_unset_stamps_fall_back_to_the_log_time(tmp_path):
    topics, stamps, values = example(zero_stamps=True)
    write_rosbag2(tmp_path / 'bag', 'mcap', topics)
    recording = read_recording(tmp_path / 'bag')
    log_times = np.array(sorted({t for t, _ in topics[DEFLECTION][1]}))
    # the repeated message has its own log time: both kept, in log-time order
    times = recording.signals['shoulder'].times
    assert len(times) == len(stamps) + 1
    assert recording.origin_ns == log_times[0]
    np.testing.assert_allclose(times, (log_times - log_times[0]) / NS, rtol=0, atol=1e-12)


def test_csv(tmp_path):
    path = tmp_path / 'decay.csv'
    t = np.arange(0.0, 1.0, 1e-3)
    rows = ['t,shoulder,elbow'] + [f'{x!r},{math.sin(x)!r},{math.cos(x)!r}' for x in t.tolist()]
    path.write_text('\n'.join(rows) + '\n')
    recording = read_recording(path)
    assert recording.setpoints is None and recording.origin_ns == 0
    np.testing.assert_array_equal(recording.signals['elbow'].times, t)
    np.testing.assert_array_equal(recording.signals['shoulder'].values, np.sin(t))


@pytest.mark.parametrize('content,message', [
    ('time,a\n0,1\n', 'header t,<joint>'),
    ('t\n0\n', 'header t,<joint>'),
    ('t,a,a\n0,1,2\n', 'repeated joint names'),
    ('t,a\n0,1\n0.1,x\n', 'line 3: not a number'),
    ('t,a\n0,1,2\n', 'line 2 has 3 columns'),
    ('t,a\n', 'no samples'),
])
def test_csv_refused(tmp_path, content, message):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    with pytest.raises(RecordingError, match=message):
        read_recording(path)


def test_inputs_refused(tmp_path, bags):
    paths, _, _ = bags
    with pytest.raises(RecordingError, match='no such file'):
        read_recording(tmp_path / 'missing.mcap')
    (tmp_path / 'notes.txt').write_text('x')
    with pytest.raises(RecordingError, match='unknown input'):
        read_recording(tmp_path / 'notes.txt')
    with pytest.raises(RecordingError, match='without metadata.yaml'):
        read_recording(tmp_path)
    with pytest.raises(RecordingError, match=r'no topic /nope \(it has: /flexible_axis_sim'):
        read_recording(paths['mcap'], '/nope')
    with pytest.raises(RecordingError, match='carries trajectory_msgs/msg/JointTrajectory'):
        read_recording(paths['mcap'], '/joint_trajectory')
    (tmp_path / 'broken.mcap').write_bytes(b'\x89MCAP0\r\n garbage')
    with pytest.raises(RecordingError, match='cannot read'):
        read_recording(tmp_path / 'broken.mcap')


# ---- the writer, read back by an independent reader -------------------------------------------


def test_recorder_writes_what_ros2_bag_and_foxglove_read(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics, stamps, values = example(count=2500)
    path = tmp_path / 'out' / 'run.mcap'
    qos = offered_qos_yaml([QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)])
    with McapRecorder(path) as recorder:
        channels = {topic: recorder.add_topic(topic, msgtype, qos)
                    for topic, (msgtype, _) in topics.items()}
        for topic, (_, messages) in topics.items():
            for log_time, message in messages:
                recorder.write(channels[topic], log_time, serialize(message))
        with pytest.raises(ValueError, match='already recorded'):
            recorder.add_topic(DEFLECTION, JOINT_STATE)
    assert recorder.counts == {topic: len(m) for topic, (_, m) in topics.items()}

    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            JOINT_STATE: 'ros2msg', JOINT_TRAJECTORY: 'ros2msg'}
        channels_read = {c.topic: c for c in summary.channels.values()}
        assert set(channels_read) == set(topics)
        statistics = summary.statistics
        assert statistics.message_count == sum(len(m) for _, m in topics.values())
        assert statistics.chunk_count >= 1
        for channel in channels_read.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert statistics.channel_message_counts[channel.id] == len(
                topics[channel.topic][1])
            profile = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert profile[0]['reliability'] == 1 and profile[0]['depth'] == 100
            assert profile[0]['history'] == 1 and profile[0]['durability'] == 2
        metadata = list(reader.iter_metadata())
        assert [(m.name, m.metadata) for m in metadata] == [('rosbag2', {'ROS_DISTRO':
                                                                         'jazzy'})]
        decoded = {topic: [] for topic in topics}
        for _, channel, message, ros_message in reader.iter_decoded_messages():
            decoded[channel.topic].append((message.log_time, ros_message))
    for topic, (_, messages) in topics.items():
        assert [t for t, _ in decoded[topic]] == [t for t, _ in messages]
    for (_, original), (_, read) in zip(topics[DEFLECTION][1], decoded[DEFLECTION]):
        assert list(read.name) == list(original.name)
        assert list(read.position) == list(original.position)
        assert (read.header.stamp.sec, read.header.stamp.nanosec) == (
            original.header.stamp.sec, original.header.stamp.nanosec)
    first = decoded['/joint_trajectory'][3][1]
    assert list(first.points[0].positions) == list(topics['/joint_trajectory'][1][3][1]
                                                   .points[0].positions)
    # and the package's own reader (rosbags; it checks the RIHS01 hashes against the schemas)
    check_recording(read_recording(path), stamps, values)
