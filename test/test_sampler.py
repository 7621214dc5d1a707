"""
Tests of MotionSampler: the fast single-instant evaluation equals the exact evaluator.

The reference here is ShapedMotion.evaluate (itself tested against closed forms and brute-force
convolution elsewhere); phi_k is checked against its series summed in exact rationals.
"""
from fractions import Fraction
import math

import numpy as np
import pytest
from sampler_check import assert_sampler_agrees

from vibration_shaping_ros.core import sampler as sampler_module
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner, PROFILES
from vibration_shaping_ros.core.sampler import MotionSampler, phi_3_to_6
from vibration_shaping_ros.core.shapers import SHAPER_NAMES

LIMITS = JointLimits(1.5, 8.0, 150.0)
MODES = (Mode(5.0, 0.05), Mode(17.0, 0.02))
ROS_EPOCH = 1.8e9  # s: absolute ROS times are this large


def methods():
    return [profile if shaper == 'none' else f'{profile}+{shaper}'
            for profile in PROFILES for shaper in SHAPER_NAMES]


def sampled(motion, times):
    return np.array([motion.state_at(t) for t in times]).T


def off_event_times(motion, count=600, seed=0):
    """Random instants over the motion and around it, none within 1 us of an event."""
    rng = np.random.default_rng(seed)
    span = motion.end_time - motion.start_time
    times = rng.uniform(motion.start_time - 0.1 * span, motion.end_time + 0.1 * span, count)
    events = motion.event_times()
    nearest = np.min(np.abs(times[:, None] - events[None, :]), axis=1)
    return times[nearest > 1e-6]


def phi_exact(k, x):
    return float(sum(Fraction(x) ** i / math.factorial(i + k) for i in range(60)))


@pytest.mark.parametrize('x', [-1.0, -0.73, -0.1, -1e-9, 0.0, 1e-9, 0.2, 0.999, 1.0])
def test_phi_matches_its_series_in_exact_rationals(x):
    for k, value in zip(range(3, 7), phi_3_to_6(x)):
        assert value == pytest.approx(phi_exact(k, x), rel=1e-15, abs=0)


@pytest.mark.parametrize('start_time', [0.0, ROS_EPOCH])
@pytest.mark.parametrize('method', methods())
def test_every_method_samples_exactly(method, start_time):
    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, start_time)
    assert_sampler_agrees(motion, off_event_times(motion))


def test_rest_before_and_after_the_motion_is_exact():
    motion = MotionPlanner.from_method('damped_jerk+zvd', LIMITS, MODES).plan(0.2, 1.1, 3.0)
    for time in (motion.start_time - 5.0, motion.start_time - 1e-9):
        assert motion.state_at(time) == (0.2, 0.0, 0.0, 0.0)
    # at the start itself the jerk jumps (right-continuous): position, velocity, acceleration
    np.testing.assert_allclose(motion.state_at(motion.start_time)[:3], (0.2, 0.0, 0.0),
                               rtol=0, atol=1e-15)
    for time in (motion.end_time, motion.end_time + 1e-9, motion.end_time + 1e6):
        assert motion.state_at(time) == (1.1, 0.0, 0.0, 0.0)


def test_right_continuous_at_event_times():
    """At an event the sampler gives the limit from the right (jerk jumps there)."""
    motion = MotionPlanner.from_method('jerk_limited+zv', LIMITS, MODES).plan(0.0, 1.0, 0.0)
    events = motion.event_times()[1:-1]
    right = motion.evaluate(events + 1e-9)
    left = motion.evaluate(events - 1e-9)
    jumps = np.abs(right[3] - left[3]) > 1.0
    assert jumps.any()
    fast = sampled(motion, events)
    np.testing.assert_allclose(fast[3], right[3], rtol=0, atol=1e-6 * LIMITS.max_jerk)
    np.testing.assert_allclose(fast[:3], right[:3], rtol=0, atol=1e-7)


@pytest.mark.parametrize('damping', [0.3, 0.9])
def test_fast_decays_are_cut_into_short_intervals(damping):
    """With s = z w large the intervals are cut so that |s tau| <= 1 about their centres."""
    modes = (Mode(40.0, damping),)
    motion = MotionPlanner('damped_jerk', LIMITS, modes).plan(0.0, 2.0, ROS_EPOCH)
    decay = modes[0].decay_rate
    assert len(motion.sampler) >= decay * motion.duration / 2.0
    # Both evaluators derive the k-th derivative through E^(k) = q^(k-1) - s E^(k-1), which
    # amplifies rounding about s-fold per order: at s = 226 /s both drift ~1e-10 from a direct
    # convolution of the reference's acceleration (checked by hand), far inside the limits'
    # tolerance of 1e-6.
    assert_sampler_agrees(motion, off_event_times(motion, 2000), relative=1e-9)


def test_replanned_motions_sample_exactly():
    planner = MotionPlanner.from_method('damped_jerk+zv', LIMITS, MODES)
    motion = planner.plan(0.0, 1.5, ROS_EPOCH)
    for instant, goal in ((0.3, -0.5), (0.55, 0.8), (0.6, 0.8)):
        motion = motion.replanned(ROS_EPOCH + instant, goal)
        times = off_event_times(motion)
        assert_sampler_agrees(motion, times[times >= motion.valid_from])


def test_delayed_sampler_equals_a_fresh_one():
    motion = MotionPlanner.from_method('ruckig+zvd', LIMITS, MODES).plan(0.2, 1.1, 0.0)
    motion.sampler  # built before the delay: the delayed motion shifts it
    delayed = motion.delayed(0.25)
    fresh = MotionSampler.of(delayed)
    assert delayed.sampler is not fresh
    for time in off_event_times(delayed):
        np.testing.assert_allclose(delayed.state_at(time), fresh.state(time), rtol=0,
                                   atol=1e-12 * LIMITS.max_jerk)


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zvd'])
def test_vectorised_derivatives_are_the_single_instant_state_bitwise(method):
    """The vectorised derivatives (Pieces) run state's arithmetic: the same doubles, rest too."""
    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, ROS_EPOCH)
    times = np.concatenate([off_event_times(motion, 300), motion.event_times()])
    np.testing.assert_array_equal(motion.sampler.derivatives(times, 4),
                                  sampled(motion, times))


def test_a_delay_moves_the_pieces_as_it_moves_the_intervals():
    """Pieces kept before a delay, shifted, = those of the delayed sampler's own lists."""
    motion = MotionPlanner.from_method('damped_jerk+zv', LIMITS, MODES).plan(0.2, 1.1, 0.0)
    motion.sampler.pieces()  # kept: the delayed sampler shifts them
    shifted = motion.delayed(0.25)
    motion.sampler._pieces = None
    own = motion.delayed(0.25)  # (from its shifted intervals, computed afresh)
    times = np.concatenate([off_event_times(shifted), shifted.sampler.events])
    for left in (False, True):
        np.testing.assert_array_equal(shifted.sampler.derivatives(times, 7, left),
                                      own.sampler.derivatives(times, 7, left))
    np.testing.assert_array_equal(shifted.sampler.events, motion.sampler.events + 0.25)
    assert np.all(np.isin(shifted.sampler.events[:-1], shifted.sampler.intervals()[0]))


def test_a_wrong_remainder_term_is_caught(monkeypatch):
    """The agreement check is sensitive: the undamped phi on a damped motion must fail it."""
    motion = MotionPlanner('damped_jerk', LIMITS, (Mode(5.0, 0.2),)).plan(0.0, 1.0, 0.0)
    monkeypatch.setattr(sampler_module, 'phi_3_to_6', lambda x: phi_3_to_6(0.0))
    with pytest.raises(AssertionError):
        assert_sampler_agrees(motion, off_event_times(motion))


def test_a_sampled_motion_is_freed_without_the_cyclic_collector():
    """The sampler refers to its motion weakly: no reference cycle, memory freed at once."""
    import gc
    import weakref

    enabled = gc.isenabled()
    gc.disable()
    try:
        motion = MotionPlanner.from_method('damped_jerk+zv', LIMITS, MODES).plan(0.2, 1.1)
        motion.state_at(0.3)
        delayed = motion.delayed(0.1)  # its sampler shares the rows of motion's
        for time in (0.3, 0.6):
            motion.state_at(time)
            delayed.state_at(time)
        refs = [weakref.ref(motion), weakref.ref(delayed)]
        del motion, delayed
        assert [ref() for ref in refs] == [None, None]
    finally:
        if enabled:
            gc.enable()


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'jerk_limited+zvd', 'ruckig+ei',
                                    'quintic'])
def test_table_samples_as_the_motion_and_needs_it_no_more(method):
    """
    A SampleTable (every interval's data at once) samples as the lazy sampler does.

    It pickles (what crosses from the trajectory_generator's planner process), keeps no
    reference to the motion, and shifted(delay) is the table of the delayed motion.
    """
    import pickle

    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, ROS_EPOCH / 1e6)
    times = off_event_times(motion)
    table = pickle.loads(pickle.dumps(motion.sampler.table()))
    assert len(table) == len(motion.sampler)
    expected = motion.evaluate(times)
    scale = np.max(np.abs(expected), axis=1) + 1.0
    del motion  # the table stands alone
    actual = np.array([table.state(t) for t in times]).T
    assert np.all(np.abs(actual - expected) <= 1e-11 * scale[:, None])
    again = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, ROS_EPOCH / 1e6)
    delayed = again.delayed(0.3)
    shifted = table.shifted(0.3)
    for time in off_event_times(delayed):
        np.testing.assert_allclose(shifted.state(time), delayed.state_at(time), rtol=0,
                                   atol=1e-11 * LIMITS.max_jerk)


def test_table_of_a_gone_motion_is_refused():
    """A lazy sampler whose motion is gone cannot fill a table (nor a row)."""
    sampler = MotionPlanner.from_method('damped_jerk+zv', LIMITS, MODES).plan(0.2, 1.1).sampler
    with pytest.raises(RuntimeError, match='no longer exists'):
        sampler.table()


@pytest.mark.parametrize('method', ['damped_jerk+zvd', 'ruckig+ei', 'quintic'])
def test_vectorised_derivatives_equal_the_single_instant_state(method):
    """derivatives(times) = state(t) for each t: before, during and after the motion."""
    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, ROS_EPOCH)
    times = np.concatenate([off_event_times(motion, 300), motion.event_times()])
    values = motion.sampler.derivatives(times, 4)
    single = sampled(motion, times)
    scale = np.array([1.1, LIMITS.max_velocity, LIMITS.max_acceleration, LIMITS.max_jerk])
    for order in range(4):
        np.testing.assert_allclose(values[order], single[order], rtol=0,
                                   atol=1e-11 * scale[order])
    np.testing.assert_array_equal(motion.sampler.derivatives(times, 2), values[:2])
    with pytest.raises(ValueError):
        motion.sampler.derivatives(times, 8)


def test_left_derivatives_are_the_limits_from_the_left_and_anchors_continue_a_piece():
    motion = MotionPlanner.from_method('jerk_limited+zv', LIMITS, MODES).plan(0.0, 1.0, 0.0)
    events = motion.event_times()
    inner = events[1:-1]
    left = motion.sampler.derivatives(inner, 4, left=True)
    # ShapedMotion.evaluate just before each event, continued to it by its jerk
    before = motion.evaluate(inner - 1e-7)
    reach = before[:3] + 1e-7 * np.array([before[1], before[2], before[3]])
    np.testing.assert_allclose(left[2], reach[2], rtol=0, atol=1e-6 * LIMITS.max_jerk * 1e-7
                               + 1e-9)
    np.testing.assert_allclose(left[3], before[3], rtol=0, atol=1e-5 * LIMITS.max_jerk)
    right = motion.sampler.derivatives(inner, 4)
    assert np.max(np.abs(right[3] - left[3])) > 1.0  # the jerk jumps: two different pieces
    # a time evaluated on the piece of another anchor: that piece's analytic continuation,
    # which a piece of degree <= 5 (no smoothing here) equals by its Taylor expansion
    anchor = np.full(3, 0.5 * (inner[0] + inner[1]))  # inside the first inner interval
    at = inner[0] + np.array([-1e-3, 0.0, 1e-3])
    continued = motion.sampler.derivatives(at, 4, anchors=anchor)
    middle = motion.evaluate(anchor[:1], 7)[:, 0]  # derivatives 0..6 at the anchor
    tau = at - anchor[0]
    taylor = sum(middle[n] * tau ** n / math.factorial(n) for n in range(7))
    np.testing.assert_allclose(continued[0], taylor, rtol=0, atol=1e-12)
    assert abs(continued[0][0] - motion.evaluate(at[:1])[0, 0]) > 1e-9  # not the other piece
    # the end and the rest after it: from the left, the last piece; from the right, rest
    end = np.array([motion.end_time])
    assert motion.sampler.derivatives(end, 4)[:, 0].tolist() == [1.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(motion.sampler.derivatives(end, 3, left=True)[:, 0],
                               [1.0, 0.0, 0.0], rtol=0, atol=1e-9)


def test_tables_computed_together_equal_each_computed_alone():
    """
    sample_tables (one evaluation for every motion's missing Taylor data) = table() of each.

    Mixed on purpose: smoothed and unsmoothed chains, different joints' limits and modes, a
    motion half-sampled already (some rows computed), two images of one lead (phase
    synchronisation: the lead evaluated once) and a resting joint; each against an equal motion
    whose table is computed alone.
    """
    from vibration_shaping_ros.core.shaped_motion import sample_tables
    from vibration_shaping_ros.core.synchronization import phase_planned

    other = JointLimits(3.0, 12.0, 200.0)
    slow_modes = (Mode(2.5, 0.02), Mode(9.8, 0.06))

    def motions():
        result = [MotionPlanner.from_method('damped_jerk+zv', LIMITS, MODES).plan(0.2, 1.1, 0.5),
                  MotionPlanner.from_method('ruckig+zvd', other, slow_modes).plan(-1.0, 0.3),
                  MotionPlanner.from_method('ruckig', LIMITS, ()).plan(0.0, -0.7, 0.1),
                  MotionPlanner.from_method('jerk_limited+ei', other, MODES).plan(0.4, 0.6)]
        result += phase_planned([MotionPlanner.from_method('damped_jerk+zvd', limits, MODES)
                                 for limits in (LIMITS, other, LIMITS)],
                                [0.0, 1.0, 0.5], [0.8, 0.2, 0.5], 0.2)
        return result

    together, alone = motions(), motions()
    together[0].state_at(0.7)  # a row computed before: kept, the others computed with the rest
    tables = sample_tables(together)
    for motion, table, single in zip(alone, tables, [m.sampler.table() for m in alone]):
        assert len(table) == len(single)
        times = np.concatenate([off_event_times(motion, 200), motion.event_times()])
        expected = np.array([single.state(t) for t in times])
        actual = np.array([table.state(t) for t in times])
        scale = np.max(np.abs(expected), axis=0) + 1.0
        assert np.all(np.abs(actual - expected) <= 1e-13 * scale)
