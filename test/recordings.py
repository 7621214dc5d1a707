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
    """Return a JointState stamped at `stamp_ns` (0: unset)."""
    return _T[JOINT_STATE](header=header(stamp_ns), name=list(names),
                           position=_array(positions), velocity=_array(velocities),
                           effort=_array(()))


def setpoint(names, stamp_ns, positions, velocities, accelerations):
    """Return one point of the trajectory_generator's stream (time_from_start 0)."""
    point = _T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=_array(positions), velocities=_array(velocities),
        accelerations=_array(accelerations), effort=_array(()),
        time_from_start=_T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    return _T[JOINT_TRAJECTORY](header=header(stamp_ns), joint_names=list(names),
                                points=[point])


def serialize(message):
    """Return the CDR bytes of a rosbags message object."""
    return bytes(STORE.serialize_cdr(message, message.__msgtype__))


def reliable_qos():
    """Return a rosbags Qos as rosbag2 records a reliable, volatile publisher's."""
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
    """Return a rosbags message as nested dicts and lists (what mcap-ros2-support takes)."""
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


def simulated_run(path, names, plants, goals, end, noise=2e-5, acceleration_noise=0.01,
                  seed=1, storage='mcap'):
    """
    Record a run as the demo would, simulated by the core: setpoints and the plant's outputs.

    Each joint moves through `goals` ((start s, target), ruckig from rest, the most
    vibration); /joint_trajectory gets its setpoints at a jittered 500 Hz, and the exact
    response of `plants` (core FlexibleAxis, simulated on a 1 kHz grid) plus white noise goes
    to /flexible_axis_sim/deflection (std `noise`) and /flexible_axis_sim/load_acceleration
    (q1'' = q0'' + e'', std `acceleration_noise`). Stamps are the sample instants; log times
    lag them by 0.5 to 2 ms. Returns the recording's origin (ns).
    """
    from vibration_shaping_ros.core.limits import JointLimits
    from vibration_shaping_ros.core.methods import MotionPlanner

    rng = np.random.default_rng(seed)
    planner = MotionPlanner('ruckig', JointLimits(1.5, 4.0, 40.0))

    def actuator(times):
        p, v, a = np.zeros((3, len(times)))
        position = 0.0
        for start, goal in goals:
            motion = planner.plan(position, goal, start)
            position = goal
            after = times >= start
            p[after], v[after], a[after] = motion.evaluate(times[after])[:3]
        return p, v, a

    origin = 1_734_000_000 * NS
    coarse = np.arange(0.0, end, 2e-3)
    coarse[1:] += rng.uniform(-3e-4, 3e-4, len(coarse) - 1)
    fine = np.arange(0.0, end, 1e-3)
    commanded, moved = actuator(coarse), actuator(fine)
    deflection, acceleration = [], []
    for plant in plants:
        response = plant.simulate(fine, *moved, keep_states=True)
        deflection.append(response.deflection + noise * rng.standard_normal(len(fine)))
        acceleration.append(moved[2] + plant.deflection_acceleration(response.states, moved[2])
                            + acceleration_noise * rng.standard_normal(len(fine)))
    stamps = origin + np.round(fine * NS).astype(np.int64)
    setpoint_stamps = origin + np.round(coarse * NS).astype(np.int64)
    count = len(names)

    def states(values):
        return [(int(s) + 2_000_000, joint_state(names, s, [row[k] for row in values]))
                for k, s in enumerate(stamps)]

    topics = {
        '/flexible_axis_sim/deflection': (JOINT_STATE, states(deflection)),
        '/flexible_axis_sim/load_acceleration': (JOINT_STATE, states(acceleration)),
        '/joint_trajectory': (JOINT_TRAJECTORY, [
            (int(s) + 500_000, setpoint(names, s, [commanded[0][k]] * count,
                                        [commanded[1][k]] * count, [commanded[2][k]] * count))
            for k, s in enumerate(setpoint_stamps)]),
    }
    write_rosbag2(path, storage, topics)
    return origin
