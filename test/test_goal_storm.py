"""
Reliability: the trajectory_generator under load, bounded history, ROS-time precision.

test_goal_storm starts the INSTALLED trajectory_generator (found as `ros2 run` finds it) and a
publisher process of its own (goal_storm_publisher.py) that sends 1000 goals per second for 10 s,
a quarter of them malformed. While the storm lasts the node must keep streaming, stay
continuous and within its limits, refuse the malformed goals with reasons, and not grow; after
it, reach the last valid goal and exit cleanly on SIGINT. The measured figures are printed.

The others: a motion replanned 5000 times keeps a short reference; a move planned at a ROS
time (~1.8e9 s) with a phase shorter than the time resolution there; a replan the core
refuses (in the planner process) is tried again rather than losing its goal.
"""
import contextlib
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from installed import installed_executable
from node_harness import CONFIG, load_config, NAMES, SpinThread, wait_for
import numpy as np
import pytest
from rclpy.node import Node
from test_trajectory_generator import Harness, TIGHT, unique_namespace
from trajectory_msgs.msg import JointTrajectory
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.reference import ruckig_reference
from vibration_shaping_ros.core.shaped_motion import LIMIT_TOLERANCE
from vibration_shaping_ros.nodes import trajectory_generator
from vibration_shaping_ros.tools.bench import cpu_seconds

PUBLISHER = Path(__file__).resolve().parent / 'goal_storm_publisher.py'
REFUSING = Path(__file__).resolve().parent / 'refusing_planner.py'
SLOW = Path(__file__).resolve().parent / 'slow_planner.py'
STORM_S = 10.0
GOAL_RATE_HZ = 1000.0
SEED = 20240611
#: The node must stream at more than this share of rate_hz during the storm (a loose bound:
#: this 2-core machine also runs the publisher and the receiving test).
RATE_SHARE = 0.5
#: Allowed growth (kB) of the node's median RSS, last third of the storm against the first.
RSS_GROWTH_KB = 4 * 1024
RSS_PERIOD = 0.1  # s
#: Substrings of the rejection reasons, one per malformed kind the publisher sends.
REASONS = {'unknown': 'unknown joint(s): no_such_joint', 'nan': 'is not finite (nan)',
           'length': '2 joint names but 1 positions', 'empty': 'empty goal',
           'duplicated': 'duplicated joint name(s)'}


def rss_kb(pid):
    """Return the resident set size (kB) of process `pid`, from /proc/<pid>/status."""
    with open(f'/proc/{pid}/status') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for {pid}')


class Receiver:
    """Record the setpoints and the diagnostics of the generator in `namespace`."""

    def __init__(self, context, namespace):
        self.node = Node('storm_probe', context=context, namespace=namespace)
        self.hardware_id = f'{namespace}/trajectory_generator'
        self.setpoints = []
        self.statuses = []  # (receive time, {key: value})
        self.node.create_subscription(JointTrajectory, 'joint_trajectory', self.setpoints.append,
                                      2000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      200)
        self._spinner = SpinThread(context, self.node)

    def _on_diagnostics(self, message):
        for status in message.status:
            if status.hardware_id == self.hardware_id:
                self.statuses.append((time.time(), {kv.key: kv.value for kv in status.values}))

    def close(self):
        self._spinner.close()


@contextlib.contextmanager
def uncaptured(request):
    """Let prints reach the terminal (like capsys.disabled(), which the executor cannot use)."""
    capture = request.config.pluginmanager.getplugin('capturemanager')
    if capture is None:
        yield
        return
    with capture.global_and_fixture_disabled():
        yield


def stream_arrays(setpoints):
    """Stamps (n,) in ns and positions, velocities, accelerations (n, joints) of setpoints."""
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                       for m in setpoints], dtype=np.int64)
    arrays = [np.array([getattr(m.points[0], field) for m in setpoints])
              for field in ('positions', 'velocities', 'accelerations')]
    return (stamps, *arrays)


def joint_limits():
    joints = load_config()['/**']['ros__parameters']['joints']
    return {name: JointLimits(joints[name]['max_velocity'], joints[name]['max_acceleration'],
                              joints[name]['max_jerk'], joints[name]['min_position'],
                              joints[name]['max_position']) for name in NAMES}


def check_continuous(stamps, positions, velocities, accelerations):
    """
    Assert the limits on every sample and bounded changes between consecutive stamps (ns).

    The node samples its motions on its local time axis (seconds since its start-up, which
    came less than a minute before the first setpoint), where doubles are ~1e-14 s apart: a
    sample is the motion at an instant off by at most that much. Every bound allows, besides
    LIMIT_TOLERANCE, the next derivative's limit times twice that resolution (negligible; at
    absolute clock seconds, ~1.8e9, it would be 0.48 us and matter).
    """
    scale = 1.0 + LIMIT_TOLERANCE
    assert np.all(np.diff(stamps) > 0), 'stamps do not increase'
    resolution = 2.0 * float(np.spacing((stamps[-1] - stamps[0]) * 1e-9 + 60.0))
    dt = np.diff(stamps) * 1e-9 + resolution
    for j, (name, limits) in enumerate(joint_limits().items()):
        checks = [
            ('|v|', np.abs(velocities[:, j]), limits.max_velocity, limits.max_acceleration),
            ('|a|', np.abs(accelerations[:, j]), limits.max_acceleration, limits.max_jerk),
            ('position above', positions[:, j], limits.max_position, limits.max_velocity),
            ('position below', -positions[:, j], -limits.min_position, limits.max_velocity),
        ]
        for what, values, bound, rate in checks:
            worst = int(np.argmax(values))
            allowed = bound + LIMIT_TOLERANCE * abs(bound) + rate * resolution
            assert values[worst] <= allowed, (name, what, values[worst], bound,
                                              stamps[worst] * 1e-9)
        steps = [
            ('position step', positions, limits.max_velocity),
            ('velocity step', velocities, limits.max_acceleration),
            ('acceleration step', accelerations, limits.max_jerk),
        ]
        for what, values, bound in steps:
            excess = np.abs(np.diff(values[:, j])) - (bound * dt * scale + TIGHT)
            worst = int(np.argmax(excess))
            assert excess[worst] <= 0.0, (name, what, np.abs(np.diff(values[:, j]))[worst],
                                          bound * dt[worst], stamps[worst] * 1e-9)


def test_goal_storm(rclpy_context, monkeypatch, tmp_path, request):
    executable, env = installed_executable(monkeypatch, 'trajectory_generator')
    rate_hz = load_config()['/**/trajectory_generator']['ros__parameters']['rate_hz']
    namespace = unique_namespace()
    node_out = open(tmp_path / 'node.log', 'w+')
    node = subprocess.Popen([executable, '--ros-args', '--params-file', str(CONFIG),
                             '-r', f'__ns:={namespace}'],
                            cwd=tmp_path, env=env, stdout=node_out, stderr=subprocess.STDOUT)
    receiver = storm = None
    report_path = tmp_path / 'storm.json'
    rss = []  # (wall time, kB)

    def node_output():
        node_out.seek(0)
        return node_out.read()

    try:
        receiver = Receiver(rclpy_context, namespace)
        assert wait_for(lambda: receiver.setpoints, 30.0, node), 'no setpoints from the node'
        storm = subprocess.Popen(
            [sys.executable, str(PUBLISHER), str(CONFIG), namespace, str(STORM_S),
             str(GOAL_RATE_HZ), str(SEED), str(report_path)],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + STORM_S + 40.0
        cpu = [(time.monotonic(), cpu_seconds(node.pid))]
        while storm.poll() is None and time.monotonic() < deadline:
            assert node.poll() is None, 'the node died during the storm:\n' + node_output()
            rss.append((time.time(), rss_kb(node.pid)))
            time.sleep(RSS_PERIOD)
        cpu.append((time.monotonic(), cpu_seconds(node.pid)))
        assert storm.wait(timeout=5.0) == 0, storm.stdout.read()
        report = json.loads(report_path.read_text())
        final = [report['last_valid'][name] for name in NAMES]

        # after the storm: at rest at the last valid goal of every joint
        def at_final_goal():
            point = receiver.setpoints[-1].points[0]
            return (np.allclose(point.positions, final, rtol=0.0, atol=TIGHT)
                    and not any(point.velocities))

        assert wait_for(at_final_goal, 20.0, node), (
            list(receiver.setpoints[-1].points[0].positions), final)

        # the diagnostics of a moment later: every goal the node received is accounted for
        settled = time.time()
        assert wait_for(lambda: receiver.statuses[-1][0] > settled + 1.0, 10.0, node)
        status = receiver.statuses[-1][1]
        accepted, superseded, rejected = (int(status.get(key, 0)) for key in (
            'goals_accepted', 'goals_superseded', 'goals_rejected'))

        node.send_signal(signal.SIGINT)
        assert node.wait(timeout=15.0) == 0, node_output()
    finally:
        for process in (storm, node):
            if process is not None and process.poll() is None:
                process.kill()
                process.wait()
        if receiver is not None:
            receiver.close()
    log = node_output()
    node_out.close()
    assert 'Traceback' not in log, log

    stamps, positions, velocities, accelerations = stream_arrays(receiver.setpoints)
    start, end = report['start'], report['end']
    during = (stamps * 1e-9 >= start) & (stamps * 1e-9 <= end)
    achieved = np.count_nonzero(during) / (end - start)
    periods = np.diff(stamps[during]) * 1e-9
    periods = periods if periods.size else np.array([math.inf])
    rss_during = [kb for t, kb in rss if start <= t <= end]
    assert rss_during, (start, end, rss[:1], rss[-1:])
    third = max(1, len(rss_during) // 3)
    rss_first = float(np.median(rss_during[:third]))
    rss_last = float(np.median(rss_during[-third:]))
    reasons = {kind for kind, text in REASONS.items()
               if any(text in values.get('last_rejection_reason', '')
                      for t, values in receiver.statuses if start <= t <= end + 1.0)}
    received = accepted + superseded + rejected
    with uncaptured(request):
        print(f'\ngoal storm: {report["sent"]} goals in {end - start:.2f} s '
              f'({report["achieved_rate_hz"]:.0f} Hz sent, {report["malformed"]} malformed); '
              f'node received {received}: {accepted} accepted, {superseded} superseded, '
              f'{rejected} rejected\n'
              f'goal storm: setpoints {achieved:.1f} Hz during the storm (rate_hz {rate_hz:g}), '
              f'period median {np.median(periods) * 1e3:.2f} ms, p99 '
              f'{np.percentile(periods, 99) * 1e3:.2f} ms, max {np.max(periods) * 1e3:.1f} ms\n'
              f'goal storm: node RSS first third {rss_first / 1024:.1f} MB, last third '
              f'{rss_last / 1024:.1f} MB ({len(rss_during)} samples); node CPU '
              f'{100 * (cpu[1][1] - cpu[0][1]) / (cpu[1][0] - cpu[0][0]):.0f} % of one core, '
              f'{os.cpu_count()} cores\n'
              f'goal storm: {status.get("plans_late", "?")} plan(s) ready too late and redone, '
              f'{status.get("replans_failed", "?")} replan(s) refused by the core and retried, '
              f'look-ahead {float(status.get("lookahead_s", "nan")) * 1e3:.1f} ms at the end')

    assert achieved > RATE_SHARE * rate_hz, f'{achieved:.1f} Hz'
    assert rss_last - rss_first <= RSS_GROWTH_KB, (rss_first, rss_last)
    check_continuous(stamps, positions, velocities, accelerations)
    # malformed goals are rejected, and only those (exactly so when DDS delivered every goal)
    assert received <= report['sent']
    assert received >= 0.9 * report['sent'], 'the node lost more than 10 % of the goals'
    assert 0 < rejected <= report['malformed']
    if received == report['sent']:
        assert rejected == report['malformed']
    # it followed the goals during the storm (not only the last one, after it)
    assert accepted >= STORM_S, 'less than one plan per second during the storm'
    assert np.all(np.ptp(positions[during], axis=0) > 0.1)
    assert reasons == set(REASONS), f'reasons seen in /diagnostics: {sorted(reasons)}'
    assert status['last_goal_rejected'] == 'false'  # the last goal was valid
    assert 'goal rejected:' in log


# ---- the history of a replanned motion ---------------------------------------------------------


def test_replanned_history_stays_bounded():
    """
    Replan one motion 5000 times in quick succession: its reference stays short.

    ShapedMotion.replanned keeps only the reference pieces the filter chain still looks at
    (the last `span` seconds before the replan instant), so the reference holds about
    (replans per span) + (pieces of one plan) pieces, however long it has been replanned.
    """
    limits = JointLimits(3.0, 12.0, 200.0, -3.1, 3.1)
    planner = MotionPlanner('ruckig', limits, (Mode(17.0, 0.08),), 'zv')
    rng = np.random.default_rng(7)
    motion = planner.plan(0.0, 1.0, 0.0)
    assert motion.span > 0.0
    time_ = 0.01
    counts = []
    for _ in range(5000):
        motion = motion.replanned(time_, rng.uniform(-3.0, 3.0))
        time_ += rng.uniform(0.5e-3, 5e-3)
        breaks = motion.reference.breaks
        # nothing is kept that ends before the filter window of the replan instant
        assert len(breaks) < 3 or breaks[1] > motion.valid_from - motion.span
        counts.append(len(motion.reference.coefficients))
    replans_per_span = motion.span / 0.5e-3
    assert max(counts) <= 2 * replans_per_span + 16, max(counts)
    assert max(counts[-1000:]) <= max(counts[:1000]) + 8, (max(counts[:1000]),
                                                           max(counts[-1000:]))
    assert math.isfinite(motion.end_time) and motion.limit_violations() == ()


# ---- far from t = 0 -----------------------------------------------------------------------------


def test_reference_with_a_phase_shorter_than_the_time_resolution():
    """
    Plan at a ROS time (~1.8e9 s) a move whose brake phase lasts 2 ns.

    Doubles there are 0.24 us apart, so the phase would end where it starts: it used to raise
    'reference breaks must increase strictly' and so reject a valid goal.
    """
    start = 1797000273.498537
    state = (0.023698383221975487, 3.0000000000000004, 0.0)  # a hair above max_velocity
    goal = -1.2411544735547213
    near_zero = ruckig_reference(state, goal, 3.0, 12.0, 200.0, 0.0)
    assert np.diff(near_zero.breaks)[0] < 1e-8  # the short phase, where it is resolvable
    reference = ruckig_reference(state, goal, 3.0, 12.0, 200.0, start)
    assert np.all(np.diff(reference.breaks) > 0.0)
    assert reference.final_position == goal
    assert reference.end_time - start == pytest.approx(near_zero.end_time, abs=1e-6)
    assert np.allclose(reference.state(start), state, rtol=0.0, atol=1e-6)


def test_failed_replan_is_tried_again(rclpy_context, monkeypatch):
    """A replan the core refuses does not lose the goal: a later batch plans it."""
    # a planner process whose core refuses the first 3 replans
    monkeypatch.setattr(trajectory_generator, 'PLANNER_COMMAND', [sys.executable, str(REFUSING),
                                                                  '3'])
    harness = Harness(rclpy_context)
    try:
        node = harness.node
        harness.send_and_wait(['elbow'], [1.2])
        assert harness.wait_for(lambda: node._now() > node.motions['elbow'].start_time + 0.2)
        assert node._now() < node.motions['elbow'].end_time  # still moving
        harness.send_and_wait(['elbow'], [-0.4])
        assert node._replans_failed == 3
        assert harness.wait_for(lambda: abs(harness.setpoints[-1].points[0].positions[2] + 0.4)
                                < TIGHT and not any(harness.setpoints[-1].points[0].velocities))
        status, values = harness.last_status()
        assert values['replans_failed'] == '3' and values['last_goal_rejected'] == 'false'
        assert node._goals_rejected == 0
    finally:
        harness.close()


def test_planner_duty_holds_back_batches(rclpy_context, monkeypatch, tmp_path):
    """
    While goals keep coming, a batch waits after the last one's reply (PLANNER_DUTY).

    The planner process sleeps 20 ms per batch: with PLANNER_DUTY 0.5 the next batch reaches
    it at least ~20 ms after the reply (at once without the hold-off), and every goal still
    ends where the last one said.
    """
    delay = 0.02
    log = tmp_path / 'requests.txt'
    monkeypatch.setattr(trajectory_generator, 'PLANNER_COMMAND',
                        [sys.executable, str(SLOW), str(delay), str(log)])
    harness = Harness(rclpy_context)
    try:
        node = harness.node
        harness.send_and_wait(['elbow'], [0.3])  # (the first plan: start-up costs)
        targets = np.linspace(0.4, 1.0, 40)
        for target in targets:  # a goal every 2 ms, each replanning the moving joint
            harness.send(['elbow'], [target])
            time.sleep(0.002)
        assert harness.wait_for(
            lambda: abs(harness.setpoints[-1].points[0].positions[2] - targets[-1]) < TIGHT
            and not any(harness.setpoints[-1].points[0].velocities), timeout=20.0)
        times = np.loadtxt(log, ndmin=2)
        received, replied = times[1:, 0], times[:-1, 1]
        planning = times[:-1, 1] - times[:-1, 0]
        assert len(times) >= 4  # batches, fewer than the goals (coalesced)
        hold = np.minimum(planning * (1.0 / trajectory_generator.PLANNER_DUTY - 1.0),
                          trajectory_generator.PLANNER_MAX_HOLD)
        # (the reply's planning time ends a hair before `replied`)
        assert np.all(received - replied >= hold - 1e-3), (received - replied, hold)
        assert node._goals_rejected == 0
    finally:
        harness.close()


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v', '-s']))
