"""
Tests of the trajectory_generator's planner process and of its serialized messages.

nodes/planner_process.py and nodes/trajectory_cdr.py.

PlanningService is the planner's work without the process: its plans are compared with the
core's own (the same calls), its ~/planned_trajectory with the motions evaluated directly.
PlannerProcess is tested with real child processes: killed (SIGKILL), hung (SIGSTOP), closed.
The serialized messages are checked by deserializing them with rclpy.
"""
import os
from pathlib import Path
import pickle
import signal
import subprocess
import sys
import threading
import time
import weakref

import jtc
import numpy as np
import pytest

from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.shaped_motion import evaluate_schedule, synchronized
from vibration_shaping_ros.core.synchronization import (path_deviation, phase_planned,
                                                        phase_replanned, SYNCHRONIZATIONS)
from vibration_shaping_ros.nodes import planner_process
from vibration_shaping_ros.nodes.planner_process import (
    BuildReply,
    BuildRequest,
    decode,
    PathDeviation,
    PlannedMotion,
    PlannerProcess,
    PlanningService,
    PlanReply,
    PlanRequest,
    Ready,
    Setup,
    WorkItem,
)
from vibration_shaping_ros.nodes.trajectory_cdr import encode_joint_trajectory, SetpointEncoder

NAMES = ('a', 'b', 'c')
LIMITS = {'a': JointLimits(1.5, 8.0, 150.0, -2.0, 2.0), 'b': JointLimits(1.0, 4.0, 40.0),
          'c': JointLimits(3.0, 12.0, 200.0)}
MODES = {'a': (Mode(5.0, 0.05), Mode(17.0, 0.02)), 'b': (Mode(2.5, 0.02),),
         'c': (Mode(12.0, 0.05), Mode(31.0, 0.08))}
RATE_HZ = 500.0
ROOT = Path(__file__).resolve().parents[1]


def planners(method='damped_jerk+zv'):
    return {name: MotionPlanner.from_method(method, LIMITS[name], MODES[name])
            for name in NAMES}


def holds(plans, time=-1.0):
    return {name: PlannedMotion.of(planner.hold(0.1, time), True)
            for name, planner in plans.items()}


def service(synchronization='none', method='damped_jerk+zv'):
    plans = planners(method)
    worker = PlanningService()
    assert worker.handle(Setup(3, NAMES, plans, synchronization)).generation == 3
    return worker, plans


def request(serial, bases, goals, now, replan_at=None, generation=3):
    items = tuple(WorkItem(name, bases[name].ref, goal) for name, goal in goals.items())
    return PlanRequest(serial, generation, now, now + 0.02 if replan_at is None else replan_at,
                       items)


def same_motion(a, b):
    return (np.array_equal(a.reference.breaks, b.reference.breaks)
            and np.array_equal(a.reference.coefficients, b.reference.coefficients)
            and a.smoothing == b.smoothing and a.shaper == b.shaper
            and a.valid_from == b.valid_from and a.start_time == b.start_time)


# ---- PlanningService ---------------------------------------------------------------------


def test_plans_from_rest_and_replans_are_the_cores():
    worker, plans = service()
    bases = holds(plans)
    reply = worker.handle(request(1, bases, {'a': 1.2, 'c': -0.7}, now=1.0))
    assert isinstance(reply, PlanReply) and reply.error is None and reply.rejected is None
    assert set(reply.motions) == {'a', 'c'} and not reply.failed
    for name, goal in (('a', 1.2), ('c', -0.7)):
        planned = reply.motions[name]
        assert planned.from_rest
        assert same_motion(planned.motion, plans[name].plan(0.1, goal, 1.0))
        assert (planned.start_time, planned.end_time, planned.goal) == (
            planned.motion.start_time, planned.motion.end_time, goal)
    # a moving joint is replanned from replan_at, from the motion it was sent with (delayed)
    moving = reply.motions['a'].delayed(0.004)
    again = worker.handle(request(2, {'a': moving}, {'a': -0.3}, now=1.3, replan_at=1.33))
    planned = again.motions['a']
    assert not planned.from_rest and planned.valid_from >= 1.33
    expected = plans['a'].plan(0.1, 1.2, 1.0).delayed(0.004).replanned(1.33, -0.3)
    assert same_motion(planned.motion, expected)


def test_the_table_sent_samples_the_motion():
    worker, plans = service()
    reply = worker.handle(request(1, holds(plans), {'b': 0.9}, now=0.5))
    planned = pickle.loads(pickle.dumps(reply.motions['b'].delayed(0.01)))
    motion = planned.motion
    times = np.linspace(motion.start_time - 0.1, motion.end_time + 0.1, 513) + 1.3e-5
    expected = motion.evaluate(times)
    sampled = np.array([planned.table.state(t) for t in times]).T
    np.testing.assert_allclose(sampled, expected, rtol=0, atol=1e-9)


def test_synchronized_batch_from_rest_ends_together():
    worker, plans = service('time')
    reply = worker.handle(request(1, holds(plans), {'a': 1.0, 'b': -0.4, 'c': 0.3}, now=0.0))
    ends = [reply.motions[name].end_time for name in NAMES]
    assert max(ends) - min(ends) < 1e-9
    expected = synchronized([plans[n].plan(0.1, g, 0.0) for n, g in
                             zip(NAMES, (1.0, -0.4, 0.3))])
    for name, motion in zip(NAMES, expected):
        assert same_motion(reply.motions[name].motion, motion)


def test_path_deviation_of_the_built_trajectory():
    """Its distance from the straight line: the core's measure of the motions ('phase': ~0)."""
    goals = {'a': 1.0, 'b': -0.4, 'c': 0.3}
    deviations = {}
    for synchronization in SYNCHRONIZATIONS:
        worker, plans = service(synchronization, 'ruckig+zv')
        reply = worker.handle(request(1, holds(plans), goals, now=0.0))
        assert reply.synchronization == synchronization and reply.note == ''
        assert worker.path_deviation() is None  # (nothing built yet)
        built = worker.handle(BuildRequest(2, 0, 0.0, {n: (reply.motions[n].ref,)
                                                       for n in NAMES}))
        deviation = worker.path_deviation()
        assert built.error is None and deviation.serial == 2
        assert worker.path_deviation() is None  # (once per build)
        motions = [reply.motions[name].motion for name in NAMES]
        expected = path_deviation(motions, [0.1] * 3, [goals[name] for name in NAMES])
        deviations[synchronization] = deviation.path_deviation
        # (the interpolation is the motion to ~1e-10; the instants sampled differ)
        assert deviation.path_deviation == pytest.approx(expected, rel=1e-3, abs=1e-9)
    assert deviations['none'] > deviations['time'] > 1e-3 > 1e-9 > deviations['phase']
    # one joint: nothing to synchronise
    worker, plans = service('phase', 'ruckig+zv')
    reply = worker.handle(request(1, holds(plans), {'a': 0.5}, now=0.0))
    assert reply.synchronization == 'none'


def test_phase_batches_are_the_cores_and_fall_back_to_time_off_the_line():
    worker, plans = service('phase', 'ruckig+zv')
    goals = {'a': 1.0, 'b': -0.4, 'c': 0.3}
    first = worker.handle(request(1, holds(plans), goals, now=0.0))
    expected = phase_planned([plans[n] for n in NAMES], [0.1] * 3, [goals[n] for n in NAMES],
                             0.0)
    for name, motion in zip(NAMES, expected):
        assert same_motion(first.motions[name].motion, motion)
        assert first.motions[name].from_rest
    bases = {name: first.motions[name] for name in NAMES}
    # on the line (60 % of the way): one phase motion again
    along = {name: 0.1 + 0.6 * (goals[name] - 0.1) for name in NAMES}
    kept = worker.handle(request(2, bases, along, now=0.3, replan_at=0.32))
    assert kept.synchronization == 'phase' and kept.note == '' and not kept.failed
    replanned, _ = phase_replanned([bases[n].motion for n in NAMES], 0.32,
                                   [along[n] for n in NAMES])
    for name, motion in zip(NAMES, replanned):
        assert same_motion(kept.motions[name].motion, motion)
    # off the line: per joint, said so
    off = worker.handle(request(3, bases, {'a': 0.2, 'b': 0.2, 'c': 0.2}, now=0.3,
                                replan_at=0.32))
    assert off.synchronization == 'time' and 'off the line' in off.note
    for name in NAMES:
        assert same_motion(off.motions[name].motion, bases[name].motion.replanned(0.32, 0.2))
    # a phase plan that cannot be made rejects the batch
    worker, plans = service('phase', 'ruckig+zv')
    reply = worker.handle(request(1, holds(plans), {'a': 5.0, 'b': 0.0}, now=0.0))
    assert reply.rejected is not None and 'in phase' in reply.rejected and not reply.motions


def test_a_trajectory_batch_is_the_cores_shaped_trajectory():
    from vibration_shaping_ros.core.trajectory_shaping import (JointModel, JointTrajectory,
                                                               shape_trajectory, TrajectoryPoint)

    worker, plans = service('none', 'ruckig+zv')
    trajectory = JointTrajectory(NAMES, (
        TrajectoryPoint(0.0, (0.1, 0.1, 0.1), (0.0,) * 3, (0.0,) * 3),
        TrajectoryPoint(0.5, (0.5, 0.0, 0.4), (0.5, -0.2, 0.4), (0.0,) * 3),
        TrajectoryPoint(1.2, (0.9, -0.3, 0.6), (0.0,) * 3, (0.0,) * 3)))
    bases = holds(plans)
    items = tuple(WorkItem(name, bases[name].ref, goal, 'trajectory')
                  for name, goal in zip(NAMES, (0.9, -0.3, 0.6)))
    reply = worker.handle(PlanRequest(1, 3, 0.0, 0.0, items, trajectory))
    assert reply.rejected is None and reply.error is None, reply.rejected or reply.error
    joints = [JointModel(name, LIMITS[name], MODES[name]) for name in NAMES]
    expected = shape_trajectory(trajectory, joints, 'ruckig+zv', [(0.1, 0.0, 0.0)] * 3)
    assert reply.shaped == (expected.time_scale, expected.path_deviation,
                            expected.transition_duration)
    for name, motion in zip(NAMES, expected.motions):
        assert same_motion(reply.motions[name].motion, motion) and reply.motions[name].from_rest
    # a later goal replans a shaped joint like any motion: continuous where it takes over
    later = worker.handle(request(4, {'a': reply.motions['a']}, {'a': 0.2}, now=0.4,
                                  replan_at=0.42))
    assert not later.failed and not later.motions['a'].from_rest
    new, old = later.motions['a'].motion, reply.motions['a'].motion
    np.testing.assert_allclose(new.evaluate([new.valid_from])[:3],
                               old.evaluate([new.valid_from])[:3], rtol=0, atol=1e-9)
    assert new.goal == 0.2 and not new.limit_violations(new.valid_from)
    # moving joints, and chains of too many impulses, are refused with the reason
    moving = dict(bases, a=reply.motions['a'])
    refused = worker.handle(PlanRequest(2, 3, 0.5, 0.5, tuple(
        WorkItem(name, moving[name].ref, 0.0, 'trajectory') for name in NAMES), trajectory))
    assert 'a moving' in refused.rejected and not refused.motions
    worker, plans = service('none', 'ruckig+zvd')
    refused = worker.handle(PlanRequest(1, 3, 0.0, 0.0, items, trajectory))
    assert 'impulses' in refused.rejected


def test_failed_replans_and_rejected_batches(monkeypatch):
    from vibration_shaping_ros.core.shaped_motion import ShapedMotion

    worker, plans = service()
    first = worker.handle(request(1, holds(plans), {'a': 1.5, 'b': 0.8}, now=0.0))

    def refusing(motion, time, goal):
        raise RuntimeError('no replan holds the limits')

    monkeypatch.setattr(ShapedMotion, 'replanned', refusing)
    moving = {name: first.motions[name] for name in ('a', 'b')}
    reply = worker.handle(request(2, moving, {'a': 0.0, 'b': 0.0}, now=0.2))
    assert reply.failed == {'a': 'no replan holds the limits',
                            'b': 'no replan holds the limits'}
    assert not reply.motions and reply.rejected is None
    # a joint that cannot be planned from rest rejects the whole batch, with the reason
    monkeypatch.setattr(MotionPlanner, 'plan', lambda *args: (_ for _ in ()).throw(
        RuntimeError('no motion holds the jerk limit')))
    reply = worker.handle(request(3, holds(plans), {'c': 0.5}, now=5.0))
    assert reply.rejected == 'c: cannot plan to 0.5: no motion holds the jerk limit'
    assert not reply.motions


def test_internal_errors_are_replies_not_crashes():
    worker, plans = service()
    reply = worker.handle(request(1, holds(plans), {'a': 0.5}, now=0.0, generation=4))
    assert reply.error is not None and 'generation 4' in reply.error and not reply.motions
    reply = worker.handle(BuildRequest(2, 0, 0.0, {'nope': ()}))
    assert isinstance(reply, BuildReply) and reply.data is None and 'Error' in reply.error
    with pytest.raises(TypeError):
        worker.handle('what?')


def test_planned_trajectory_is_the_motion_as_the_controller_interpolates_it():
    """
    The message is every joint's schedule (a replan included), as the controller runs it.

    Its points, interpolated by the port of the joint_trajectory_controller (jtc.py), are the
    motion within 1e-7 of each joint's range of motion.
    """
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    worker, plans = service()
    first = worker.handle(request(1, holds(plans), {'a': 1.4, 'b': -0.6, 'c': 0.9}, now=0.0))
    replan = worker.handle(request(2, {'a': first.motions['a']}, {'a': -1.0}, now=0.3,
                                   replan_at=0.35))
    schedules = {'a': (first.motions['a'].ref, replan.motions['a'].ref),
                 'b': (first.motions['b'].ref,), 'c': (first.motions['c'].ref,)}
    start, stamp_ns = 0.31, 1_797_000_000_123_456_789
    reply = worker.handle(BuildRequest(3, stamp_ns, start, schedules))
    assert reply.error is None
    message = deserialize_message(reply.data, JointTrajectory)
    assert list(message.joint_names) == list(NAMES)
    stamp, names, received = jtc.points_of(message)
    assert stamp == stamp_ns
    assert jtc.validate(names, received, NAMES, stamp, stamp) is None
    assert received[0].time_ns == 0 and reply.points == len(received)
    assert reply.degree == 5 and all(len(p.accelerations) == 3 for p in received)
    motions = {'a': [decode(ref) for ref in schedules['a']], 'b': [decode(schedules['b'][0])],
               'c': [decode(schedules['c'][0])]}
    end = max(schedule[-1].end_time for schedule in motions.values())
    assert start + received[-1].time_ns * 1e-9 >= end - 1e-9
    # fewer points than a 500 Hz grid over the same motion
    assert len(received) < 0.5 * (end - start) * RATE_HZ
    final = received[-1]
    assert final.velocities == [0.0] * 3 and final.accelerations == [0.0] * 3
    assert final.positions == pytest.approx([-1.0, -0.6, 0.9], abs=1e-12)
    controller = jtc.Trajectory(stamp, received, stamp, received[0])
    instants = np.linspace(0, received[-1].time_ns, 3001).astype(np.int64)
    commanded = np.array([controller.sample(stamp + int(k)) for k in instants])  # (n, 3, j)
    for j, name in enumerate(NAMES):
        exact = evaluate_schedule(motions[name], start + instants * 1e-9)
        span = max(np.ptp(exact[0]), 1e-3)
        assert np.max(np.abs(commanded[:, 0, j] - exact[0])) <= 1e-7 * span, name
        assert np.allclose(commanded[:, 1:, j].T, exact[1:3], rtol=0,
                           atol=1e-6 * np.max(np.abs(exact[1:3]))), name
    assert len(reply.relative_error) == 4 and reply.relative_error[0] <= 1e-7


def test_a_planned_motion_started_later_is_not_decoded_again():
    """The stream delays motions from rest: the build reuses the planned motion's data."""
    worker, plans = service()
    reply = worker.handle(request(1, holds(plans), {'a': 1.4}, now=0.0))
    planned = reply.motions['a']
    later = planned.delayed(0.0123)
    motion = worker._motion(later.ref)
    assert motion.start_time == planned.start_time + 0.0123
    assert all(row is not None for row in motion.sampler._rows)  # shared, not recomputed
    times = np.linspace(0.0, motion.end_time + 0.1, 301)
    np.testing.assert_array_equal(motion.evaluate(times), decode(later.ref).evaluate(times))


def built_ahead_case(goals=None, now=2.0):
    """Return a service that built a trajectory of holds, then planned `goals` at `now`."""
    worker, plans = service()
    rest = holds(plans)
    schedules = {name: (motion.ref,) for name, motion in rest.items()}
    assert worker.handle(BuildRequest(1, 0, 1.0, schedules)).error is None
    reply = worker.handle(request(2, rest, goals or {'a': 1.4, 'c': -0.6}, now=now))
    return worker, schedules, reply


def started(schedules, reply, delay):
    """Return the schedules the stream asks for: the plan's motions started `delay` later."""
    return {**schedules, **{name: (motion.delayed(delay).ref,)
                            for name, motion in reply.motions.items()}}


def test_a_trajectory_built_ahead_is_the_one_asked_for():
    """Built right after the plan (the stream's delay unknown), it is the build of the request."""
    worker, schedules, reply = built_ahead_case()
    assert worker.ahead_due
    worker.build_ahead()
    asked = BuildRequest(3, 1_797_000_000_123_456_789, 2.0 + 0.0037,
                         started(schedules, reply, 0.0037))
    ahead = worker.handle(asked)
    fresh, _, _ = built_ahead_case()  # the same plan, built when asked
    direct = fresh.handle(asked)
    assert ahead.ahead and not direct.ahead and ahead.error is None
    assert (ahead.points, ahead.degree) == (direct.points, direct.degree)
    np.testing.assert_allclose(ahead.relative_error, direct.relative_error, rtol=1e-6)
    (stamp, _, first), (_, _, second) = (jtc.points_of(deserialize(r.data))
                                         for r in (ahead, direct))
    assert stamp == asked.stamp_ns  # (built before the stamp was known, stamped now)
    assert [p.time_ns for p in first] == [p.time_ns for p in second]
    for field_name in ('positions', 'velocities', 'accelerations'):
        np.testing.assert_allclose([getattr(p, field_name) for p in first],
                                   [getattr(p, field_name) for p in second], rtol=0, atol=1e-12)
    # its path deviation follows as for any build
    assert worker.path_deviation().serial == 3


@pytest.mark.parametrize('change', ['other_schedule', 'two_delays', 'two_delays_late', 'start',
                                    'moving_joint', 'replan', 'soon_after'])
def test_a_build_ahead_is_used_only_when_exact(change):
    """What the stream asks for is built afresh unless it is what was built ahead."""
    worker, schedules, reply = built_ahead_case()
    asked = started(schedules, reply, 0.002)
    start = 2.002
    if change == 'other_schedule':  # a joint not in the plan has another motion now
        asked['b'] = (PlannedMotion.of(planners()['b'].hold(0.2, -1.0), True).ref,)
    elif change.startswith('two_delays'):  # (the start fits one delay, then the other)
        asked['c'] = (reply.motions['c'].delayed(0.003).ref,)
        start += 0.001 if change.endswith('late') else 0.0
    elif change == 'start':
        start += 1e-6
    elif change == 'moving_joint':  # b still moves at the plan's now: nothing built ahead
        moving = (PlannedMotion.of(planners()['b'].plan(0.1, 0.5, 1.95), True).ref,)
        worker.handle(BuildRequest(3, 0, 1.9, {**schedules, 'b': moving}))
        reply = worker.handle(request(4, holds(planners()), {'a': 1.4}, now=2.1))
        asked = {**schedules, 'b': moving, 'a': (reply.motions['a'].delayed(0.002).ref,)}
        start = 2.102
    elif change == 'replan':  # from a moving motion: not shifted by the stream's delay
        moving = reply.motions['a']
        reply = worker.handle(request(4, {'a': moving}, {'a': -0.3}, now=2.5, replan_at=2.52))
        assert not worker.ahead_due
        return
    elif change == 'soon_after':  # goals keep coming: plans first
        reply = worker.handle(request(4, holds(planners()), {'b': 0.4}, now=2.0 + 0.01))
        assert not worker.ahead_due
        return
    assert worker.ahead_due
    worker.build_ahead()
    built = worker.handle(BuildRequest(5, 0, start, asked))
    assert built.error is None and not built.ahead


def test_serve_builds_ahead_while_idle_and_sends_the_deviation_after():
    """Through the channel: the reply to a plan, its build ahead, the build, its deviation."""
    from multiprocessing import Pipe
    worker, schedules, _ = built_ahead_case()
    assert worker.path_deviation().serial == 1  # (that build's, out of the way)
    ours, theirs = Pipe()
    thread = threading.Thread(target=planner_process.serve, args=(theirs, worker), daemon=True)
    thread.start()
    try:
        rest = holds(planners())
        ours.send(request(3, rest, {'b': 0.7}, now=3.0))
        reply = ours.recv()
        assert isinstance(reply, PlanReply) and reply.error is None
        time.sleep(0.3)  # (idle: the planner builds the plan's trajectory)
        ours.send(BuildRequest(4, 0, 3.0 + 0.004, started(schedules, reply, 0.004)))
        built = ours.recv()
        assert isinstance(built, BuildReply) and built.ahead and built.error is None
        began = time.monotonic()
        deviation = ours.recv()
        assert isinstance(deviation, PathDeviation) and deviation.serial == 4
        assert time.monotonic() - began >= planner_process.FOLLOW_UP_IDLE_S * 0.9
    finally:
        ours.close()
        thread.join(timeout=5.0)
    assert not thread.is_alive()  # (it ends when the channel closes)


class _CycleMaker:
    """A service whose requests leave reference cycles (garbage only the collector frees)."""

    ahead_due = False
    deviation_due = False

    def __init__(self):
        self.inside = False
        self.collections_inside = 0
        self.marker = None

    def on_collection(self, phase, info):
        if phase == 'start' and self.inside:
            self.collections_inside += 1

    def handle(self, message):
        self.inside = True
        try:
            for _ in range(5000):  # past the collector's first threshold (700) many times
                cycle = _Node()
                cycle.me = cycle
            cycle.me = cycle
            self.marker = weakref.ref(cycle)
            return message
        finally:
            self.inside = False


class _Node:
    pass


def test_serve_collects_garbage_between_requests_only():
    """
    No garbage collection during a request; its cycles are collected once the channel is quiet.

    With the automatic collector on, the 5000 cycles of the request would start collections
    in the middle of it; serve has it off and collects after FOLLOW_UP_IDLE_S of quiet. The
    collector is on again once serve ends.
    """
    import gc
    from multiprocessing import Pipe
    maker = _CycleMaker()
    gc.callbacks.append(maker.on_collection)
    ours, theirs = Pipe()
    thread = threading.Thread(target=planner_process.serve, args=(theirs, maker), daemon=True)
    thread.start()
    try:
        ours.send('work')
        assert ours.recv() == 'work'
        assert maker.collections_inside == 0
        deadline = time.monotonic() + 5.0
        while maker.marker() is not None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert maker.marker() is None  # collected while idle
    finally:
        ours.close()
        thread.join(timeout=5.0)
        gc.callbacks.remove(maker.on_collection)
    assert not thread.is_alive() and gc.isenabled()


def test_idle_collector_collects_the_young_generations_and_all_of_them_one_time_in_ten():
    """Nine collections of generations 0-1, then one of all: the automatic collector's ratio."""
    import gc
    generations = []

    def record(phase, info):
        if phase == 'start':
            generations.append(info['generation'])

    with planner_process.IdleCollector() as collector:
        assert not gc.isenabled()
        gc.callbacks.append(record)
        try:
            for _ in range(2 * planner_process.GC_FULL_EVERY):
                collector.collect()
        finally:
            gc.callbacks.remove(record)
    assert gc.isenabled()
    full = [1] * (planner_process.GC_FULL_EVERY - 1) + [2]
    assert generations == full + full


def deserialize(data):
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory
    return deserialize_message(data, JointTrajectory)


def test_the_planner_process_imports_no_rclpy(tmp_path):
    """What the child runs: plan and build, in a fresh interpreter, and rclpy is not loaded."""
    script = tmp_path / 'probe.py'
    script.write_text(
        'import sys\n'
        'sys.path.insert(0, sys.argv[1])\n'
        'from test_planner_process import BuildRequest, holds, request, service\n'
        'worker, plans = service()\n'
        'reply = worker.handle(request(1, holds(plans), {"a": 1.0}, now=0.0))\n'
        'rest = holds(plans)\n'
        'built = worker.handle(BuildRequest(2, 0, 0.0, {n: ((reply.motions.get(n) or rest[n])'
        '.ref,) for n in plans}))\n'
        'assert built.data and reply.motions\n'
        'print(sorted(m for m in sys.modules if m.split(".")[0] in '
        '("rclpy", "rpyutils", "trajectory_msgs")))\n')
    result = subprocess.run([sys.executable, str(script), str(ROOT / 'test')],
                            env=child_environment(), capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '[]', result.stdout


def child_environment():
    """Return the environment of a child interpreter importing this checkout's package."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), env.get('PYTHONPATH')]))
    return env


# ---- PlannerProcess: the real child ------------------------------------------------------


class Probe:
    """Collects what a PlannerProcess reports."""

    def __init__(self):
        self.messages = []
        self.faults = []
        self.event = threading.Event()

    def on_message(self, message):
        self.messages.append(message)
        self.event.set()

    def on_fault(self, reason):
        self.faults.append(reason)
        self.event.set()

    def wait_for(self, predicate, timeout=60.0):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.event.wait(0.05)
            self.event.clear()
        return True


def alive(pid):
    """Whether process `pid` exists and is not a zombie."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            return stream.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


@pytest.fixture
def planner():
    probe = Probe()
    process = PlannerProcess(Setup(3, NAMES, planners()), probe.on_message,
                             probe.on_fault, timeout=1.5)
    yield process, probe
    process.close()


def ready(process, probe):
    return probe.wait_for(lambda: process.ready)


def test_requests_go_through_the_child(planner):
    process, probe = planner
    assert process.state == 'starting' and not process.send(BuildRequest(0, 0, 0.0, {}))
    assert ready(process, probe)
    assert isinstance(probe.messages[0], Ready) and probe.messages[0].pid == process.pid
    assert process.send(request(7, holds(planners()), {'b': 0.5}, now=0.0))
    assert probe.wait_for(lambda: isinstance(probe.messages[-1], PlanReply))
    reply = probe.messages[-1]
    assert reply.serial == 7 and reply.motions['b'].goal == 0.5
    # a build: its reply, then (the planner idle) the path deviation of what it built
    schedules = {name: (motion.ref,) for name, motion in holds(planners()).items()}
    schedules['b'] = (reply.motions['b'].ref,)
    assert process.send(BuildRequest(9, 0, 0.0, schedules))
    assert probe.wait_for(lambda: isinstance(probe.messages[-1], PathDeviation))
    built, deviation = probe.messages[-2:]
    assert isinstance(built, BuildReply) and built.error is None and built.data
    assert built.serial == deviation.serial == 9
    assert 0.0 <= deviation.path_deviation < 1e-9  # (one joint moves: on the straight line)
    process.configure(Setup(4, NAMES, planners('ruckig+zvd')))
    assert probe.wait_for(lambda: isinstance(probe.messages[-1], Ready)
                          and probe.messages[-1].generation == 4)
    assert process.send(request(8, holds(planners()), {'b': 0.5}, now=0.0, generation=4))
    assert probe.wait_for(lambda: isinstance(probe.messages[-1], PlanReply))
    assert probe.messages[-1].motions['b'].motion.planner.family == 'ruckig'
    assert not probe.faults


def test_a_killed_child_is_reported_and_restarted(planner):
    process, probe = planner
    assert ready(process, probe)
    first = process.pid
    os.kill(first, signal.SIGKILL)
    assert probe.wait_for(lambda: probe.faults)
    assert probe.faults == [f'planner process {first} exited (status -9)']
    assert process.state in ('restarting', 'ready') and process.last_fault == probe.faults[0]
    assert not process.send(request(1, holds(planners()), {'a': 0.2}, now=0.0)) or \
        process.ready
    assert ready(process, probe) and process.restarts == 1 and process.pid != first
    assert not alive(first)
    assert process.send(request(2, holds(planners()), {'a': 0.2}, now=0.0))
    assert probe.wait_for(lambda: isinstance(probe.messages[-1], PlanReply))


def test_a_hung_child_is_killed_and_restarted(planner):
    process, probe = planner
    assert ready(process, probe)
    first = process.pid
    os.kill(first, signal.SIGSTOP)
    try:
        began = time.monotonic()
        assert process.send(request(1, holds(planners()), {'a': 0.2}, now=0.0))
        assert probe.wait_for(lambda: probe.faults, timeout=30.0)
        assert time.monotonic() - began >= 1.5  # the timeout, not sooner
        assert probe.faults == [f'planner process {first} hung (no reply for 1.5 s); killed']
        assert ready(process, probe) and process.pid != first and not alive(first)
    finally:
        if alive(first):
            os.kill(first, signal.SIGKILL)


def test_a_child_that_cannot_start_is_retried(monkeypatch):
    monkeypatch.setattr(planner_process, 'RESTART_PAUSE_S', 0.05)
    probe = Probe()
    process = PlannerProcess(Setup(3, NAMES, planners()), probe.on_message,
                             probe.on_fault, timeout=5.0,
                             command=[sys.executable, '-c', 'import sys; sys.exit(3)'])
    try:
        assert probe.wait_for(lambda: len(probe.faults) >= 2)
        assert all(fault.endswith('exited (status 3)') for fault in probe.faults)
        assert process.state == 'restarting' and not process.ready
    finally:
        process.close()


def test_close_ends_the_child_and_a_lost_parent_too(tmp_path):
    probe = Probe()
    process = PlannerProcess(Setup(3, NAMES, planners()), probe.on_message,
                             probe.on_fault, timeout=5.0)
    assert ready(process, probe)
    pid = process.pid
    process.close()
    assert not alive(pid) and not probe.faults
    # a parent killed by SIGKILL: its child ends by itself (socket closed, parent gone)
    script = tmp_path / 'parent.py'
    script.write_text(
        'import sys, time\n'
        'from vibration_shaping_ros.nodes import planner_process as pp\n'
        'sys.path.insert(0, sys.argv[1])\n'
        'from test_planner_process import planners, NAMES\n'
        'p = pp.PlannerProcess(pp.Setup(0, NAMES, planners()), lambda m: None, '
        'lambda r: None, 5.0)\n'
        'print(p.pid, flush=True)\n'
        'time.sleep(60)\n')
    parent = subprocess.Popen([sys.executable, str(script), str(ROOT / 'test')],
                              env=child_environment(), stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert alive(child)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 10.0
        while alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(child), 'the planner process outlived its parent'
    finally:
        if parent.poll() is None:
            parent.kill()


# ---- serialized messages -----------------------------------------------------------------


@pytest.mark.parametrize('names', [['a'], ['ab', 'c'], ['joint1', 'joint2', 'joint3'],
                                   ['x' * k for k in range(1, 8)]])
@pytest.mark.parametrize('count', [0, 1, 2, 7])
@pytest.mark.parametrize('frame', ['', 'w', 'base_link'])
@pytest.mark.parametrize('with_accelerations', [True, False])
def test_encoded_trajectory_is_what_rclpy_reads(names, count, frame, with_accelerations):
    """
    Every field back through rclpy's deserializer (names and frames of every length mod 4).

    Without accelerations (the points of a cubic interpolation) the field is empty.
    """
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    rng = np.random.default_rng(len(names) * 100 + count)
    times = np.sort(rng.integers(0, 5 * 10 ** 9, count))
    positions, velocities, accelerations = (rng.normal(size=(count, len(names)))
                                            for _ in range(3))
    stamp = -1_234_567_891 if count % 2 else 1_797_000_000_987_654_321
    data = encode_joint_trajectory(stamp, names, times, positions, velocities,
                                   accelerations if with_accelerations else None, frame)
    message = deserialize_message(data, JointTrajectory)
    assert message.header.frame_id == frame and list(message.joint_names) == names
    assert message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec == stamp
    assert len(message.points) == count
    for k, point in enumerate(message.points):
        assert list(point.positions) == positions[k].tolist()
        assert list(point.velocities) == velocities[k].tolist()
        assert list(point.accelerations) == (accelerations[k].tolist() if with_accelerations
                                             else [])
        assert len(point.effort) == 0
        assert (point.time_from_start.sec * 1_000_000_000 + point.time_from_start.nanosec
                == times[k])


def test_setpoint_encoder_overwrites_one_template():
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    names = ['shoulder', 'elbow', 'w']
    encoder = SetpointEncoder(names)
    for stamp, values in ((1_797_000_000_123_456_789, (1.0, -2.5, 3e-9)),
                          (5, (0.0, 0.0, -0.0))):
        message = deserialize_message(encoder.encode(stamp, values, values[::-1], (7.0,) * 3),
                                      JointTrajectory)
        assert message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec == stamp
        assert list(message.joint_names) == names and len(message.points) == 1
        point = message.points[0]
        assert list(point.positions) == list(values)
        assert list(point.velocities) == list(values[::-1])
        assert list(point.accelerations) == [7.0] * 3
        assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 0
