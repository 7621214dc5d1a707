"""
Publish a storm of goals to a trajectory_generator, from a process of its own.

    python goal_storm_publisher.py PARAMS_YAML NAMESPACE DURATION_S RATE_HZ SEED REPORT_JSON

Reads the joint names and position bounds from the `/**` section of PARAMS_YAML, waits for the
generator's goal subscription in NAMESPACE (on the ROS_DOMAIN_ID of the environment), then
publishes RATE_HZ goals per second for DURATION_S seconds on an absolute schedule: mostly valid
goals (random subsets of the joints, positions within 80 % of the bounds), with malformed ones
mixed in (unknown names, NaN, wrong lengths, empty, duplicated names). The storm ends with a
valid goal for every joint. REPORT_JSON receives what was sent: counts by kind, wall-clock start
and end of the storm, the last valid position of each joint. Used by test_goal_storm.py.
"""
import json
import math
import random
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
import yaml

#: Malformed goal kinds: every MALFORMED_EVERY-th goal is one of them, drawn at random (not in
#: turn: a periodic pattern could alias with the node's diagnostics period).
MALFORMED = ('unknown', 'nan', 'length', 'empty', 'duplicated')
MALFORMED_EVERY = 4
DISCOVERY_TIMEOUT = 30.0  # s
LINGER = 1.0  # s after the last goal, for reliable delivery


def joint_bounds(params_yaml):
    """Return [(name, low, high)] of the joints described in the `/**` section."""
    with open(params_yaml) as stream:
        parameters = yaml.safe_load(stream)['/**']['ros__parameters']
    joints = parameters['joints']
    return [(name, float(joints[name].get('min_position', -1.0)),
             float(joints[name].get('max_position', 1.0)))
            for name in parameters['joint_names']]


def malformed_goal(kind, joints, rng):
    """Return (names, positions) of a goal of the malformed `kind`."""
    names = [name for name, _, _ in joints]
    name = rng.choice(names)
    if kind == 'unknown':
        return [name, 'no_such_joint'], [0.1, 0.2]
    if kind == 'nan':
        return [name], [math.nan]
    if kind == 'length':
        return names[:2], [0.1]
    if kind == 'empty':
        return [], []
    if kind == 'duplicated':
        return [name, name], [0.1, -0.1]
    raise ValueError(kind)


def valid_goal(joints, rng, every_joint=False):
    """Return (names, positions) of a valid goal: a random subset of the joints."""
    chosen = joints if every_joint else rng.sample(joints, rng.randint(1, len(joints)))
    return ([name for name, _, _ in chosen],
            [rng.uniform(0.8 * low, 0.8 * high) for _, low, high in chosen])


def main(argv):
    params_yaml, namespace, duration, rate, seed, report_path = argv
    duration, rate = float(duration), float(rate)
    rng = random.Random(int(seed))
    joints = joint_bounds(params_yaml)
    rclpy.init()
    node = Node('goal_storm', namespace=namespace)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    publisher = node.create_publisher(JointState, 'trajectory_generator/goal', qos)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print('goal_storm: no subscriber', file=sys.stderr)
            return 1
        time.sleep(0.01)
    time.sleep(0.2)  # let the subscription match both ways

    counts = dict.fromkeys(('valid',) + MALFORMED, 0)
    last_valid = {}
    total = int(round(duration * rate))
    start_wall, start = time.time(), time.monotonic()
    for k in range(total):
        delay = start + k / rate - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
        if k == total - 1:
            names, positions = valid_goal(joints, rng, every_joint=True)
            kind = 'valid'
        elif k % MALFORMED_EVERY == MALFORMED_EVERY - 1:
            kind = rng.choice(MALFORMED)
            names, positions = malformed_goal(kind, joints, rng)
        else:
            names, positions = valid_goal(joints, rng)
            kind = 'valid'
        publisher.publish(JointState(name=names, position=positions))
        counts[kind] += 1
        if kind == 'valid':
            last_valid.update(zip(names, positions))
    end_wall, end = time.time(), time.monotonic()
    report = {'start': start_wall, 'end': end_wall, 'sent': total, 'counts': counts,
              'malformed': total - counts['valid'],
              'achieved_rate_hz': (total - 1) / (end - start), 'last_valid': last_valid}
    with open(report_path, 'w') as stream:
        json.dump(report, stream)
    time.sleep(LINGER)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
