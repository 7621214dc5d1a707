"""
Property tests of every method (profile x shaper) on random moves, limits and modes.

For any valid input, `methods.plan` either returns a motion that
- starts at rest at the start and ends at rest exactly at the goal (evaluated after end_time),
- never exceeds the velocity, acceleration, jerk and position limits on a dense sample of our
  own (uniform grid + every event time and both one-sided limits), except the jerk of the
  cubic and trapezoid profiles, whose acceleration jumps: they must report an infinite peak jerk,
- and samples the same through the fast single-instant sampler (state_at) as through evaluate,
or raises ValueError / RuntimeError with a message. Invalid inputs raise ValueError.

Example counts are small by default (VSR_HYPOTHESIS_EXAMPLES=N runs N per test); everything
else comes from the hypothesis profile test/conftest.py loads ('dev', or 'ci' under CI).
"""
from __future__ import annotations

import math

from hypothesis import assume, currently_in_test_context, event, given, strategies as st
from hypothesis_settings import example_settings as _settings
import numpy as np
import pytest
from sampler_check import assert_sampler_agrees

from vibration_shaping_ros.core import methods
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import PROFILES, UNBOUNDED_JERK_PROFILES
from vibration_shaping_ros.core.shapers import SHAPER_NAMES

TOLERANCE = 1e-6          # relative, on every limit (the library's LIMIT_TOLERANCE)
EI_SHAPERS = ('ei', '2hump_ei', '3hump_ei')


def _log_uniform(low_exponent: float, high_exponent: float) -> st.SearchStrategy:
    return st.floats(low_exponent, high_exponent).map(lambda e: 10.0 ** e)


# --- strategies ---------------------------------------------------------------------------------
@st.composite
def cases(draw, profiles=PROFILES, shapers=SHAPER_NAMES):
    profile = draw(st.sampled_from(profiles))
    shaper = draw(st.sampled_from(shapers))
    count = draw(st.integers(1, 2))
    if shaper in EI_SHAPERS:
        # EI designs are solved numerically per damping (seconds each, cached): a few values.
        dampings = st.sampled_from([0.0, 0.02, 0.1])
    else:
        dampings = st.one_of(st.just(0.0), st.floats(0.0, 0.9))
    modes = [Mode(draw(_log_uniform(-1, 2)), draw(dampings)) for _ in range(count)]
    velocity = draw(_log_uniform(-3, 3))
    acceleration = draw(_log_uniform(-3, 4))
    jerk = draw(st.one_of(_log_uniform(-2, 6), st.just(math.inf)))
    if profile in methods.SMOOTHED_PROFILES:
        # The periods search of the smoothed profiles is linear in A / (J Td) (reported to the
        # lead); keep it to a few dozen candidate lengths.
        assume(acceleration / (jerk * modes[0].damped_period) <= 30.0)
    start = draw(st.one_of(st.just(0.0), st.floats(-1e3, 1e3)))
    distance = draw(st.one_of(st.just(0.0), _log_uniform(-9, 4)))
    goal = start + draw(st.sampled_from([-1.0, 1.0])) * distance
    bounded = draw(st.booleans())
    low = high = None
    if bounded:
        low = min(start, goal) - draw(st.one_of(st.just(0.0), _log_uniform(-6, 2)))
        high = max(start, goal) + draw(st.one_of(st.just(0.0), _log_uniform(-6, 2)))
    limits = JointLimits(velocity, acceleration, jerk, low, high)
    start_time = draw(st.sampled_from([0.0, 12.345]))
    return profile, shaper, modes, limits, start, goal, start_time


# --- the dense check (independent of ShapedMotion.peaks) ----------------------------------------
DENSE_GRID = 3001
SAMPLER_TOLERANCE = 1e-8  # state_at vs evaluate, relative to each derivative's peak


def dense_times(motion, count=DENSE_GRID):
    """Uniform grid over the motion, every event time and its one-sided neighbours."""
    events = motion.event_times()
    events = events[(events >= motion.start_time) & (events <= motion.end_time)]
    offset = np.maximum(1e-9, 8 * np.spacing(np.abs(events)))
    return np.concatenate([np.linspace(motion.start_time, motion.end_time, count), events,
                           events - offset, events + offset])


def check_motion(motion, profile, limits, start, goal, start_time):
    """Rest at both ends, exact goal, limits on the dense sample."""
    assert motion.start_time == start_time
    assert motion.end_time >= motion.start_time
    after = motion.evaluate([motion.end_time, motion.end_time + 1e-3, motion.end_time + 1e3])
    assert np.all(after[0] == goal), (after[0], goal)
    assert np.all(after[1:] == 0.0)
    before = motion.evaluate([start_time - 1.0, start_time - 1e-9])
    np.testing.assert_allclose(before[0], start, rtol=0, atol=4 * np.spacing(abs(start) + 1.0))
    assert np.all(before[1:] == 0.0)
    at_start = motion.evaluate([start_time])
    np.testing.assert_allclose(at_start[0], start, rtol=0, atol=4 * np.spacing(abs(start) + 1.0))
    assert at_start[1] == 0.0

    states = motion.evaluate(dense_times(motion))
    assert np.all(np.isfinite(states))
    scale = 1.0 + TOLERANCE
    assert np.max(np.abs(states[1])) <= limits.max_velocity * scale
    assert np.max(np.abs(states[2])) <= limits.max_acceleration * scale
    if profile in UNBOUNDED_JERK_PROFILES:
        # (an acceleration within 1e-12 of its limit throughout is rounding to peaks: it has
        # no jump to find, e.g. a velocity-limited move of 1e4 rad at 1e-3 rad/s)
        if goal != start and np.max(np.abs(states[2])) > 1e-12 * limits.max_acceleration:
            assert motion.peaks()[2] == math.inf
    else:
        events = motion.event_times()
        events = events[(events >= motion.start_time) & (events <= motion.end_time)]
        # The jerk AT an event is not defined (it jumps there; two events that coincide in
        # exact arithmetic may lie an ulp apart, with a spurious sliver between them): its
        # one-sided limits are what must hold, so the exact event instants are left out.
        one_sided = np.ones(states.shape[1], dtype=bool)
        one_sided[DENSE_GRID:DENSE_GRID + len(events)] = False
        assert np.max(np.abs(states[3, one_sided])) <= limits.max_jerk * scale
        # ... and no acceleration jump hides at an event (evaluate's jerk is one-sided there)
        offset = np.maximum(1e-9, 8 * np.spacing(np.abs(events)))
        jumps = np.abs(motion.evaluate(events + offset)[2] - motion.evaluate(events - offset)[2])
        allowed = (2 * (events + offset - (events - offset)) * limits.max_jerk * scale
                   + 1e-9 * limits.max_acceleration)
        assert np.all(jumps <= allowed)
    # All shapers offered here are positive: rest-to-rest motions never overshoot.
    span = abs(goal - start)
    margin = TOLERANCE * max(span, 1e-300) + 4 * np.spacing(max(abs(start), abs(goal)))
    assert np.min(states[0]) >= min(start, goal) - margin
    assert np.max(states[0]) <= max(start, goal) + margin
    assert not motion.limit_violations()
    assert_sampler_agrees(motion, np.linspace(motion.start_time, motion.end_time, DENSE_GRID),
                          SAMPLER_TOLERANCE, peaks=states)


def plan_or_explain(method, start, goal, limits, modes, start_time):
    try:
        motion = methods.plan(method, start, goal, limits, modes, start_time)
    except (ValueError, RuntimeError) as error:
        assert str(error).strip(), f'{type(error).__name__} without a message'
        if currently_in_test_context():             # --hypothesis-show-statistics
            event(f'raised {type(error).__name__}')
        return None
    if currently_in_test_context():
        event('planned')
    return motion


# --- properties ---------------------------------------------------------------------------------
def plan_case(case):
    """Plan a drawn case (see plan_or_explain); None if refused with a message."""
    profile, shaper, modes, limits, start, goal, start_time = case
    method = profile if shaper == 'none' else f'{profile}+{shaper}'
    return plan_or_explain(method, start, goal, limits, modes, start_time)


def check_case(case, motion):
    profile, _, _, limits, start, goal, start_time = case
    check_motion(motion, profile, limits, start, goal, start_time)


@_settings(150)
@given(cases())
def test_every_method_holds_its_guarantees(case):
    motion = plan_case(case)
    if motion is not None:
        check_case(case, motion)


@_settings(60)
@given(cases(profiles=('jerk_limited', 'damped_jerk', 'ruckig', 'quintic'),
             shapers=('none', 'zv', 'mzv', 'zvd', 'zvdd')))
def test_jerk_bounded_methods_hold_their_guarantees(case):
    """The profiles that must honour the jerk limit, with the closed-form shapers."""
    motion = plan_case(case)
    if motion is not None:
        check_case(case, motion)


@_settings(40)
@given(cases(shapers=('none', 'zv', 'zvd', 'ei')), st.floats(0.0, 1.0))
def test_synchronized_motions_hold_their_guarantees(case, stretch):
    """A motion stretched to end later (as synchronize_joints does) keeps every guarantee."""
    motion = plan_case(case)
    if motion is None:
        return
    end = motion.end_time + stretch * (motion.end_time - motion.start_time + 1.0)
    stretched = motion.stretched(end)
    assert stretched.end_time == pytest.approx(end, rel=1e-12, abs=1e-9)
    check_case(case, stretched)


@pytest.mark.parametrize('method', list(PROFILES) + ['ruckig+zvd', 'damped_jerk+zv',
                                                     'trapezoid+ei', 'cubic+mzv'])
@pytest.mark.parametrize('start, goal, limits', [
    (0.0, 1.0, JointLimits(1.0, 3.0, 50.0)),
    (-3.0, 1e3, JointLimits(1e3, 1e-2, 1.0)),              # acceleration-dominated
    (5.0, 5.0 + 1e-9, JointLimits(1.0, 3.0, 50.0)),        # tiny move
    (1e3, -1e3, JointLimits(1e-2, 1e3, 1e6)),              # velocity-dominated
    (0.1, 0.3, JointLimits(0.5, 2.0, math.inf, 0.1, 0.3)),  # bounds at start and goal
])
def test_fixed_extreme_cases(method, start, goal, limits):
    modes = [Mode(3.0, 0.05), Mode(17.0, 0.2)]
    profile = methods.parse_method(method)[0]
    motion = plan_or_explain(method, start, goal, limits, modes, 0.0)
    assert motion is not None, method
    check_motion(motion, profile, limits, start, goal, 0.0)


def test_failed_shaper_design_raises_runtime_error_with_message():
    """A shaper that cannot be designed at this damping: RuntimeError with a message."""
    modes = [Mode(2.0, 0.1), Mode(5.0, 0.5)]
    with pytest.raises(RuntimeError, match=r'\S'):
        methods.plan('damped_jerk+3hump_ei', 0.0, 1.0, JointLimits(1.0, 3.0, 50.0), modes)


def test_check_motion_can_fail():
    """
    Check that the dense check sees what it must.

    A trapezoid's jerk if we pretend it is bounded, a goal that is off by one unit in the last
    place, an acceleration just over the limit.
    """
    limits = JointLimits(1.0, 3.0, 50.0)
    motion = methods.plan('trapezoid', 0.0, 1.0, limits, [])
    with pytest.raises(AssertionError):
        check_motion(motion, 'ruckig', limits, 0.0, 1.0, 0.0)
    with pytest.raises(AssertionError):
        check_motion(motion, 'trapezoid', limits, 0.0, np.nextafter(1.0, 2.0), 0.0)
    tight = JointLimits(1.0, 3.0 * (1 - 1e-5), 50.0)
    with pytest.raises(AssertionError):
        check_motion(motion, 'trapezoid', tight, 0.0, 1.0, 0.0)


# --- invalid inputs -----------------------------------------------------------------------------
_BAD_NUMBERS = [math.nan, math.inf, -math.inf, 0.0, -1.0, -1e-300]


@pytest.mark.parametrize('bad', _BAD_NUMBERS)
@pytest.mark.parametrize('position', [0, 1, 2])
def test_invalid_limits_raise_value_error(bad, position):
    values = [1.0, 2.0, 3.0]
    values[position] = bad
    if position == 2 and bad == math.inf:
        JointLimits(*values)          # an infinite jerk limit is allowed (acceleration-limited)
        return
    with pytest.raises(ValueError, match=r'\S'):
        JointLimits(*values)


@pytest.mark.parametrize('bounds', [(math.nan, None), (None, math.inf), (1.0, 0.0)])
def test_invalid_position_bounds_raise_value_error(bounds):
    with pytest.raises(ValueError, match=r'\S'):
        JointLimits(1.0, 1.0, 1.0, *bounds)


@pytest.mark.parametrize('frequency, damping', [
    (math.nan, 0.0), (math.inf, 0.0), (0.0, 0.0), (-1.0, 0.0), (1.0, 1.0), (1.0, 1.5),
    (1.0, -0.01), (1.0, math.nan), (1.0, math.inf)])
def test_invalid_modes_raise_value_error(frequency, damping):
    with pytest.raises(ValueError, match=r'\S'):
        Mode(frequency, damping)


@pytest.mark.parametrize('method', ['', 'foo', 'ruckig+foo', 'Ruckig', 'zvd',
                                    'ruckig+zv+zvd', 'damped_jerk+none+'])
def test_unknown_methods_raise_value_error(method):
    with pytest.raises(ValueError, match=r'\S'):
        methods.plan(method, 0.0, 1.0, JointLimits(1.0, 1.0, 1.0), [Mode(1.0)])


@pytest.mark.parametrize('method', PROFILES)
@pytest.mark.parametrize('start, goal', [(math.nan, 1.0), (0.0, math.nan), (0.0, math.inf),
                                         (-math.inf, 0.0), (0.0, 2.0), (-1.5, 0.0)])
def test_invalid_positions_raise_value_error(method, start, goal):
    limits = JointLimits(1.0, 1.0, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match=r'\S'):
        methods.plan(method, start, goal, limits, [Mode(1.0)])


@pytest.mark.parametrize('method', methods.SMOOTHED_PROFILES)
def test_smoothed_profiles_need_a_mode(method):
    with pytest.raises(ValueError, match=r'\S'):
        methods.plan(method, 0.0, 1.0, JointLimits(1.0, 1.0, 1.0), [])


@_settings(40)
@given(st.sampled_from(['frequency', 'damping', 'velocity', 'acceleration', 'jerk']),
       st.one_of(st.just(math.nan), st.floats(max_value=0.0),
                 st.floats(min_value=1.0, allow_infinity=True)))
def test_random_invalid_values_raise_value_error(field, value):
    """Non-positive or non-finite magnitudes, damping outside [0, 1)."""
    if field in ('frequency', 'velocity', 'acceleration', 'jerk'):
        if not (math.isnan(value) or value <= 0.0 or math.isinf(value)):
            value = -value
        if field == 'jerk' and value == math.inf:
            value = -math.inf
    elif value == 0.0:
        value = -0.5                  # damping 0 is valid
    with pytest.raises(ValueError, match=r'\S'):
        if field == 'frequency':
            Mode(value, 0.1)
        elif field == 'damping':
            Mode(1.0, value)
        else:
            limits = {'velocity': 1.0, 'acceleration': 1.0, 'jerk': 1.0}
            limits[field] = value
            JointLimits(limits['velocity'], limits['acceleration'], limits['jerk'])
