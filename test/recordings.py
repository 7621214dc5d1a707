"""
Recordings made the way other tools make them, for the readers' tests.

- `write_rosbag2`: a rosbag2 folder as `ros2 bag record` on Jazzy writes it (metadata.yaml
  version 9, mcap or sqlite3 storage), by rosbags' Writer;
- `write_foreign_mcap`: a bare .mcap file written by mcap-ros2-support (its own CDR encoder,
  from the embedded ros2msg schema), as Foxglove's tools write them.

Messages are rosbags' Jazzy message objects, serialized by rosbags. (Not by
rclpy.serialization.serialize_message: with these wheels it returns a few bytes of junk after
the message, which the middleware does not send; raw subscriptions deliver exact bytes.)
"""
import numpy as np
from rosbags.typesys import get_typestore, Stores

NS = 1_000_000_000
JOINT_STATE = 'sensor_msgs/msg/JointState'
JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
STORE = get_typestore(Stores.ROS2_JAZZY)
_T = STORE.types


def stamp(time_ns):
    return _T['builtin_interfaces/msg/Time'](sec=int(time_ns) // NS,
                                             nanosec=int(time_ns) % NS)


def header(stamp_ns):
    return _T['std_msgs/msg/Header'](stamp=stamp(stamp_ns), frame_id='')


def _array(values):
    return np.array([float(v) for v in values], dtype=np.float64)


def joint_state(names, stamp_ns, positions, velocities=()):
    """A JointState stamped at `stamp_ns` (0: unset)."""
    return _T[JOINT_STATE](header=header(stamp_ns), name=list(names),
                           position=_array(positions), velocity=_array(velocities),
                           effort=_array(()))


def setpoint(names, stamp_ns, positions, velocities, accelerations):
    """One point of the trajectory_generator's stream (time_from_start 0)."""
    point = _T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=_array(positions), velocities=_array(velocities),
        accelerations=_array(accelerations), effort=_array(()),
        time_from_start=_T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    return _T[JOINT_TRAJECTORY](header=header(stamp_ns), joint_names=list(names),
                                points=[point])


def serialize(message):
    """CDR bytes of a rosbags message object."""
    return bytes(STORE.serialize_cdr(message, message.__msgtype__))


def reliable_qos():
    """A rosbags Qos as rosbag2 records it for a reliable, volatile, keep-last publisher."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    infinite = QosTime(9223372036, 854775807)
    return Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE,
               infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)


def write_rosbag2(path, storage, topics):
    """
    Write a rosbag2 folder; `topics`: {topic: (msgtype, [(log time ns, message)])}.

    `storage`: 'mcap' or 'sqlite3'. Metadata version 9 (Jazzy's).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=STORE,
                                                    offered_qos_profiles=[reliable_qos()])
                       for topic, (msgtype, _) in topics.items()}
        merged = sorted(((time, topic, message) for topic, (_, messages) in topics.items()
                         for time, message in messages), key=lambda item: item[0])
        for time, topic, message in merged:
            writer.write(connections[topic], time, serialize(message))


def plain(message):
    """A rosbags message as nested dicts and lists (what mcap-ros2-support encodes)."""
    if hasattr(message, '__dataclass_fields__'):
        return {name: plain(getattr(message, name)) for name in message.__dataclass_fields__
                if name != '__msgtype__'}
    if isinstance(message, np.ndarray):
        return message.tolist()
    if isinstance(message, list):
        return [plain(item) for item in message]
    return message


def write_foreign_mcap(path, topics):
    """Write a bare .mcap with mcap-ros2-support; `topics` as in write_rosbag2."""
    from mcap_ros2.writer import Writer

    with open(path, 'wb') as stream:
        writer = Writer(stream)
        schemas = {msgtype: writer.register_msgdef(
            msgtype, STORE.generate_msgdef(msgtype, ros_version=2)[0])
            for msgtype, _ in topics.values()}
        merged = sorted(((time, topic, message) for topic, (_, messages) in topics.items()
                         for time, message in messages), key=lambda item: item[0])
        for time, topic, message in merged:
            writer.write_message(topic, schemas[topics[topic][0]], plain(message),
                                 log_time=time, publish_time=time)
        writer.finish()
