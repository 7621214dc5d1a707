"""Tests of ShapedMotion's own operations: time shift, evaluation equivalences, peaks."""
from dataclasses import replace
import math

import numpy as np
import pytest

from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner

LIMITS = JointLimits(1.5, 8.0, 150.0)
MODES = (Mode(5.0, 0.05), Mode(17.0, 0.02))


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+zvd', 'quintic'])
def test_delayed_is_a_pure_time_shift(method):
    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, 0.0)
    delayed = motion.delayed(0.37)
    times = np.linspace(-0.5, motion.end_time + 0.5, 301)
    np.testing.assert_allclose(delayed.evaluate(times + 0.37), motion.evaluate(times),
                               rtol=0, atol=1e-12)
    assert delayed.start_time == pytest.approx(0.37)
    assert delayed.end_time == pytest.approx(motion.end_time + 0.37)


def test_shaped_output_is_the_weighted_sum_of_shifted_unshaped_outputs():
    shaped = MotionPlanner('damped_jerk', LIMITS, MODES, 'zvd').plan(0.0, 1.0, 0.0)
    plain = MotionPlanner('damped_jerk', LIMITS, MODES).plan(0.0, 1.0, 0.0)
    times = np.linspace(0.0, shaped.end_time, 97) + 1e-4 * np.pi  # off the event instants
    expected = sum(a * plain.evaluate(times - t)
                   for a, t in zip(shaped.shaper.amplitudes, shaped.shaper.times))
    np.testing.assert_allclose(shaped.evaluate(times), expected, rtol=0, atol=1e-12)


def test_gamma_ratio_matches_its_exact_series():
    """P(n, x) / x^n = sum_m (-x)^m / (m! (m + n)) / (n-1)!, summed in exact rationals."""
    from fractions import Fraction
    import math

    from vibration_shaping_ros.core.smoothing import _gamma_ratios

    xs = (0.0, 1e-10, 2e-8, 1e-3, 0.5, 3.0, 12.0, 30.0)
    ratios = _gamma_ratios(np.array(xs))
    assert ratios.shape == (len(xs), 6)
    for column, n in enumerate(range(1, 7)):
        for row, x in enumerate(xs):
            exact = sum(Fraction(-1) ** m * Fraction(x) ** m / (math.factorial(m) * (m + n))
                        for m in range(400)) / math.factorial(n - 1)
            assert ratios[row, column] == pytest.approx(float(exact), rel=1e-13), (n, x)


def test_replanning_a_motion_at_rest_to_its_own_goal():
    """At rest nothing scales the jump detector: rounding must not read as an infinite jerk."""
    motion = MotionPlanner('damped_jerk', LIMITS, MODES[:1]).plan(0.0, 2.5, 0.0)
    again = motion.replanned(motion.end_time + 0.05, motion.goal)
    assert not again.limit_violations(motion.end_time + 0.05)
    assert again.evaluate([again.end_time + 1.0])[0, 0] == motion.goal


@pytest.mark.parametrize('method', ['jerk_limited', 'damped_jerk', 'damped_jerk+zv',
                                    'jerk_limited+zvd', 'damped_jerk+ei'])
@pytest.mark.parametrize('goal', [1.1, 0.21, 0.2001])  # full plateau, short, very short
def test_step_jerk_peak_is_the_peak_of_a_dense_sample(method, goal):
    """The closed-form peak (kernels summed at interval ends) against brute-force sampling."""
    modes = (Mode(5.0, 0.05), Mode(17.0, 0.02))
    motion = MotionPlanner.from_method(method, LIMITS, modes).plan(0.2, goal, 0.0)
    peak = motion.smoothed_step_jerk_peak()
    dense = motion.evaluate(np.linspace(motion.start_time, motion.end_time, 40001))[3]
    sampled = np.max(np.abs(dense))
    assert sampled <= peak * (1 + 1e-12)
    assert sampled >= peak * (1 - 1e-4)  # the grid misses the peak instant by < 1e-4 s
    assert peak == pytest.approx(motion.peaks()[2], rel=1e-6)


def test_step_jerk_peak_refuses_other_references():
    unsmoothed = MotionPlanner.from_method('ruckig+zvd', LIMITS, MODES).plan(0.0, 1.0)
    with pytest.raises(ValueError, match='piecewise constant acceleration'):
        unsmoothed.smoothed_step_jerk_peak()
    smoothed = MotionPlanner('damped_jerk', LIMITS, MODES[:1]).plan(0.0, 1.0)
    jerky = replace(smoothed, reference=MotionPlanner('quintic', LIMITS).plan(0.0, 1.0).reference)
    with pytest.raises(ValueError, match='piecewise constant acceleration'):
        jerky.smoothed_step_jerk_peak()


def numpy_step_jerk_peak(breaks, accelerations, smoothing, shaper):
    """
    Return the peak of the step jerk as computed before the sweep: every kernel evaluated.

    Kernels summed at both ends of every interval between event times, the active ones found
    at the interval's midpoint (numpy, vectorised): an independent formulation of the same
    closed form, the oracle of the sweep (shaped_motion.step_jerk_peak) and of the planner
    that uses it.
    """
    breaks = np.asarray(breaks, dtype=float)
    steps = np.diff(np.concatenate([[0.0], accelerations, [0.0]]))
    starts = (breaks[:, None] + shaper.times[None, :]).ravel()
    weights = (steps[:, None] * shaper.amplitudes[None, :]).ravel()
    delays = (breaks[:, None] + np.array([0.0, smoothing.length])[None, :]).ravel()
    events = np.unique((delays[:, None] + shaper.times[None, :]).ravel())
    middle = 0.5 * (events[:-1] + events[1:])[:, None] - starts[None, :]
    active = (middle > 0.0) & (middle < smoothing.length)
    peak = 0.0
    for ends in (events[:-1], events[1:]):
        lag = np.clip(ends[:, None] - starts[None, :], 0.0, smoothing.length)
        values = (active * np.exp(-smoothing.decay * lag)) @ weights
        peak = max(peak, float(np.max(np.abs(values), initial=0.0)))
    return smoothing.height * peak


def random_smoothed_cases(count, seed):
    """(planner, start, goal, start time): smoothed methods, long and very short moves."""
    rng = np.random.default_rng(seed)
    methods = ['damped_jerk', 'jerk_limited', 'damped_jerk+zv', 'damped_jerk+zvd',
               'jerk_limited+ei', 'damped_jerk+mzv']
    for index in range(count):
        limits = JointLimits(rng.uniform(0.5, 3.0), rng.uniform(2.0, 15.0),
                             rng.uniform(20.0, 300.0))
        modes = (Mode(rng.uniform(1.0, 20.0), rng.uniform(0.0, 0.3)),
                 Mode(rng.uniform(5.0, 40.0), rng.uniform(0.0, 0.2)))
        periods = None if index % 5 else int(rng.integers(1, 4))
        planner = MotionPlanner.from_method(methods[index % len(methods)], limits, modes)
        if periods is not None:
            planner = replace(planner, periods=periods)
        start = rng.uniform(-1.0, 1.0)
        scale = (1.0, 0.1, 0.01)[index % 3]
        yield planner, start, start + scale * rng.uniform(-2.0, 2.0), rng.uniform(0.0, 2e3)


def test_step_jerk_peak_sweep_equals_every_kernel_summed():
    """The sweep and the vectorised formula agree (random trapezoids, steps that coincide)."""
    from vibration_shaping_ros.core.shaped_motion import step_jerk_peak
    from vibration_shaping_ros.core.shapers import shaper_for_modes
    from vibration_shaping_ros.core.smoothing import SmoothingFilter

    rng = np.random.default_rng(11)
    shapers = [shaper_for_modes(name, (Mode(f, z),)) for name, f, z in (
        ('none', 1.0, 0.0), ('zv', 13.0, 0.05), ('zvd', 4.0, 0.0), ('ei', 21.0, 0.02))]
    for index in range(300):
        mode = Mode(rng.uniform(1.0, 30.0), rng.uniform(0.0, 0.4))
        smoothing = SmoothingFilter.for_mode(mode, int(rng.integers(1, 4)), index % 2 == 0)
        shaper = shapers[index % len(shapers)]
        widths = rng.uniform(0.001, 0.3, int(rng.integers(1, 6)))
        if index % 3 == 0:  # a width equal to the kernel: starts and ends coincide
            widths[0] = smoothing.length
        breaks = (rng.uniform(0.0, 100.0) + np.concatenate([[0.0], np.cumsum(widths)])).tolist()
        accelerations = rng.choice([-4.0, 0.0, 2.5, 4.0], len(widths)).tolist()
        expected = numpy_step_jerk_peak(breaks, accelerations, smoothing, shaper)
        assert step_jerk_peak(breaks, accelerations, smoothing, shaper) == pytest.approx(
            expected, rel=1e-11, abs=1e-12 * smoothing.height)


def test_fit_evaluates_the_motion_it_builds_exactly():
    """The planner's tries (no motion built) give the built motion's peak jerk and duration."""
    from vibration_shaping_ros.core.smoothing import SmoothingFilter

    for planner, start, goal, start_time in random_smoothed_cases(30, 3):
        for periods in (1, 2):
            smoothing = SmoothingFilter.for_mode(planner.modes[0], periods,
                                                 planner.profile == 'damped_jerk')
            acceleration = planner.limits.max_acceleration * 0.7
            motion = planner._motion(planner._reference_planner(acceleration), smoothing,
                                     start, goal, start_time)
            assert planner._step_jerk_peak(smoothing, acceleration, start, goal,
                                           start_time) == (motion.smoothed_step_jerk_peak(),
                                                           motion.duration)


def test_planner_equals_the_one_on_every_kernel_summed(monkeypatch):
    """
    The jerk tuning gives the motions it gave with the previous peak formula.

    Both runs take the same steps; the two formulas of the peak differ by rounding only
    (1e-13), so the bracket's iterates may differ as much and the acceleration found by
    its tolerance (1e-4 relative): the smoothing length is the same, the durations within
    1e-5, and both motions hold the limits.
    """
    from vibration_shaping_ros.core import methods

    cases = list(random_smoothed_cases(90, 7))
    now = [planner.plan(start, goal, start_time) for planner, start, goal, start_time in cases]
    monkeypatch.setattr(methods, 'step_jerk_peak', numpy_step_jerk_peak)
    before = [planner.plan(start, goal, start_time)
              for planner, start, goal, start_time in cases]
    identical = 0
    for new, old in zip(now, before):
        assert new.smoothing == old.smoothing
        assert new.duration == pytest.approx(old.duration, rel=1e-5)
        assert new.planner.max_acceleration == pytest.approx(old.planner.max_acceleration,
                                                             rel=2e-4)
        assert new.limit_violations() == () and old.limit_violations() == ()
        identical += np.array_equal(new.reference.coefficients, old.reference.coefficients)
    assert identical >= 0.8 * len(cases)  # most take exactly the same steps


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'jerk_limited+zvd', 'ruckig+zvd',
                                    'quintic+zv', 'trapezoid+ei'])
def test_synchronized_motions_end_together_within_limits_and_keep_cancelling(method):
    """Stretching slows the reference only: limits, goal and the cancelled modes are kept."""
    from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
    from vibration_shaping_ros.core.metrics import limits_ok, residual_amplitude
    from vibration_shaping_ros.core.shaped_motion import synchronized

    modes = (Mode(5.0, 0.05), Mode(17.0, 0.02))
    planner = MotionPlanner.from_method(method, LIMITS, modes)
    moves = [(0.0, 1.5), (0.3, 0.4), (-0.2, -0.5), (1.0, 1.0)]
    motions = [planner.plan(start, goal, 50.0) for start, goal in moves]
    together = synchronized(motions)
    slowest = max(motions, key=lambda m: m.end_time)
    assert together[motions.index(slowest)] is slowest
    axis = FlexibleAxis.from_modes(modes)
    limits = replace(LIMITS, max_jerk=np.inf) if planner.profile == 'trapezoid' else LIMITS
    for (start, goal), before, after in zip(moves, motions, together):
        assert after.end_time == pytest.approx(slowest.end_time, abs=1e-9)
        assert after.start_time == before.start_time == 50.0
        rest = after.evaluate([49.0, 50.0, after.end_time, after.end_time + 1.0])
        np.testing.assert_allclose(rest[0], [start, start, goal, goal], rtol=0, atol=1e-15)
        assert rest[0, 2:].tolist() == [goal, goal]  # exactly at the goal from the end on
        assert not after.limit_violations()
        assert limits_ok(after, limits)
        # slower, not faster: every peak is at most the original one
        pairs = zip(after.peaks()[:3], before.peaks()[:3])
        assert all(new <= old * (1 + 1e-9) + 1e-15 for new, old in pairs)
        if method in ('damped_jerk+zv', 'ruckig+zvd', 'quintic+zv'):
            # these chains cancel both modes exactly (to ~1e-13 here): they still do
            assert residual_amplitude(axis, after) < 1e-10


def test_stretch_refuses_replanned_motions_and_earlier_ends():
    motion = MotionPlanner.from_method('ruckig+zvd', LIMITS, MODES).plan(0.0, 1.0)
    with pytest.raises(ValueError, match='cannot end'):
        motion.stretched(motion.end_time - 0.1)
    assert motion.stretched(motion.end_time) is motion
    with pytest.raises(ValueError, match='from rest'):
        motion.replanned(0.3, 0.5).stretched(motion.end_time + 1.0)


def test_time_scaled_reference_is_the_same_path_slower():
    reference = MotionPlanner('ruckig', LIMITS).plan(0.2, 1.1, 3.0).reference
    slow = reference.time_scaled(0.4)
    times = np.linspace(3.0, reference.end_time, 57)
    for order in range(4):
        np.testing.assert_allclose(slow.evaluate(3.0 + (times - 3.0) / 0.4, order),
                                   reference.evaluate(times, order) * 0.4 ** order,
                                   rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match='time scaling'):
        reference.time_scaled(0.0)


@pytest.mark.parametrize('method', ['cubic', 'trapezoid', 'damped_jerk+zv'])
def test_peaks_see_the_acceleration_jumps_far_from_time_zero(method):
    """
    Peaks find acceleration jumps at absolute ROS times as near t = 0.

    At 1.8e9 s (float spacing 2.4e-7 s) peaks() samples its one-sided limits a few ulps
    from each event, not 1 ns (that is the event itself): the acceleration steps of
    cubic and trapezoid are found there as near t = 0 (infinite jerk), and the damped-jerk
    peak is the same (to the rounding of its sample instants there).
    """
    planner = MotionPlanner.from_method(method, LIMITS, MODES)
    far, near = planner.plan(0.0, 1.0, 1.8e9).peaks(), planner.plan(0.0, 1.0, 0.0).peaks()
    if method == 'damped_jerk+zv':
        assert far[2] == pytest.approx(near[2], rel=1e-5) and math.isfinite(far[2])
    else:
        assert far[2] == near[2] == math.inf


@pytest.mark.parametrize('method', ['damped_jerk+zv', 'ruckig+ei', 'quintic'])
def test_a_pickled_motion_is_the_same_motion(method):
    """References and shapers pickle as lists (what crosses processes): bitwise the same."""
    import pickle

    motion = MotionPlanner.from_method(method, LIMITS, MODES).plan(0.2, 1.1, 1.8e9 / 7.0)
    copy = pickle.loads(pickle.dumps(replace(motion), pickle.HIGHEST_PROTOCOL))
    np.testing.assert_array_equal(copy.reference.breaks, motion.reference.breaks)
    np.testing.assert_array_equal(copy.reference.coefficients, motion.reference.coefficients)
    assert (copy.reference.origin, copy.reference.final) == (motion.reference.origin,
                                                             motion.reference.final)
    assert copy.shaper == motion.shaper and not copy.shaper.times.flags.writeable
    assert (copy.planner, copy.limits, copy.smoothing) == (motion.planner, motion.limits,
                                                           motion.smoothing)
    times = np.linspace(motion.start_time - 0.1, motion.end_time + 0.1, 333)
    np.testing.assert_array_equal(copy.evaluate(times), motion.evaluate(times))
