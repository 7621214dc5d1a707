"""
Replanning while moving: ShapedMotion.replanned(t, goal) (DESIGN.md, "Replanning").

After every replan: position, velocity and acceleration are continuous at the replan instant
and at every later event (one-sided limits compared; the left limit at the instant is the
previous motion's), every limit holds from the instant on (motion.limit_violations(t) and a
dense check of our own, including acceleration jumps for the jerk-bounded profiles), the fast
sampler (state_at) agrees with evaluate, and the
final goal is reached exactly. For the methods that cancel the design mode, the residual
vibration after the last goal, computed by our own quadrature over the whole commanded
acceleration (stitched from the successive motions, each on the interval where it is valid),
stays below 0.1 % of a trapezoidal move's.

Residual of one mode (derived in test_profiles.py): R = |int a(t) e^{(s - j wd)(t - t_end)} dt|
/ wd at the end t_end of the motion, s = z w, wd = w sqrt(1 - z^2).
"""
from __future__ import annotations

import math
import random

from hypothesis import given, strategies as st
from hypothesis_settings import example_settings as _settings
import numpy as np
import pytest
from sampler_check import assert_sampler_agrees

from vibration_shaping_ros.core import methods
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import UNBOUNDED_JERK_PROFILES

TOLERANCE = 1e-6           # relative, on every limit (the library's LIMIT_TOLERANCE)
CONTINUITY = 1e-7          # relative, on one-sided limits at replan instants and events
SAMPLER_TOLERANCE = 1e-8   # state_at vs evaluate, relative to each derivative's peak
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(16)

LIMITS = JointLimits(1.0, 3.0, 40.0)
MODE = Mode(2.7, 0.1)
UNDAMPED = Mode(2.7, 0.0)
CANCELLING = {'damped_jerk': MODE, 'jerk_limited': UNDAMPED, 'ruckig+zvd': MODE}
OTHERS = ('ruckig', 'quintic', 'trapezoid', 'cubic', 'ruckig+zv', 'damped_jerk+zv',
          'jerk_limited+mzv', 'trapezoid+zvd')


# --- independent checks -------------------------------------------------------------------------
def _offset(times):
    return np.maximum(1e-9, 8 * np.spacing(np.abs(times)))


def _jerk_bounded(method):
    return methods.parse_method(method)[0] not in UNBOUNDED_JERK_PROFILES


def check_continuity(motion, instants, method, scale, before=None):
    """
    Check that one-sided limits of p, v (and a, if the jerk is bounded) agree at `instants`.

    The left limits are taken on `before` if given (the motion that governed until then).
    """
    instants = np.asarray(instants, dtype=float)
    offset = _offset(instants)
    left = (before or motion).evaluate(instants - offset)
    right = motion.evaluate(instants + offset)
    limits = motion.limits
    bounds = [CONTINUITY * scale + 2 * offset * limits.max_velocity * (1 + TOLERANCE),
              CONTINUITY * limits.max_velocity
              + 2 * offset * limits.max_acceleration * (1 + TOLERANCE)]
    if _jerk_bounded(method):
        bounds.append(CONTINUITY * limits.max_acceleration
                      + 2 * offset * limits.max_jerk * (1 + TOLERANCE))
    for order, bound in enumerate(bounds):
        gap = np.abs(right[order] - left[order])
        assert np.all(gap <= bound), (order, instants[np.argmax(gap - bound)], gap.max())


def check_limits(motion, since, method):
    """Dense check of every limit from `since` on, plus the library's own verdict."""
    assert not motion.limit_violations(since)
    limits = motion.limits
    events = motion.event_times()
    events = events[(events >= since) & (events <= motion.end_time)]
    offset = _offset(events)
    times = np.concatenate([np.linspace(since, max(since, motion.end_time), 1500), events,
                            events - offset, events + offset])
    times = times[times >= since]
    states = motion.evaluate(times)
    assert_sampler_agrees(motion, times[:1500], SAMPLER_TOLERANCE, peaks=states)
    scale = 1 + TOLERANCE
    assert np.max(np.abs(states[1])) <= limits.max_velocity * scale
    assert np.max(np.abs(states[2])) <= limits.max_acceleration * scale
    if _jerk_bounded(method):
        assert np.max(np.abs(states[3])) <= limits.max_jerk * scale
    if limits.min_position is not None:
        assert np.min(states[0]) >= limits.min_position - 1e-9
    if limits.max_position is not None:
        assert np.max(states[0]) <= limits.max_position + 1e-9


def _segments(history):
    """(motion, from, to) for each motion of a replan sequence, on the interval it governs."""
    starts = [history[0][0].start_time] + [t for _, t in history[1:]]
    ends = starts[1:] + [history[-1][0].end_time]
    return [(motion, low, max(low, high)) for (motion, _), low, high in zip(history, starts, ends)]


def stitched_residual(history, mode):
    """R at the final end of the whole commanded acceleration (each motion on its interval)."""
    s, wd = mode.decay_rate, mode.damped_omega
    end = history[-1][0].end_time
    total = 0.0
    for motion, low, high in _segments(history):
        if high <= low:
            continue
        events = motion.event_times()
        edges = np.unique(np.concatenate([[low, high], events[(events > low) & (events < high)]]))
        for a, b in zip(edges[:-1], edges[1:]):
            count = max(1, int(math.ceil((b - a) * mode.omega / 1.5)))
            cuts = np.linspace(a, b, count + 1)
            left, right = cuts[:-1, None], cuts[1:, None]
            times = (0.5 * (left + right) + 0.5 * (right - left) * _NODES).ravel()
            weights = (0.5 * (right - left) * _WEIGHTS).ravel()
            acceleration = motion.evaluate(times)[2]
            total += np.sum(weights * acceleration * np.exp((s - 1j * wd) * (times - end)))
    return abs(total) / wd


def trapezoid_residual(start, goal, mode, limits=LIMITS):
    """Residual of the single trapezoidal move (the paper's reference profile)."""
    motion = methods.plan('trapezoid', start, goal, limits, [mode])
    value = stitched_residual([(motion, motion.start_time)], mode)
    # guard: this trapezoid must not cancel the mode by accident
    assert value > 0.1 * limits.max_acceleration / mode.omega ** 2
    return value


def run_sequence(method, mode, start, steps, limits=LIMITS):
    """
    Plan start -> steps[0][1], then replan at each (instant, goal); check every step.

    `instant` is a fraction of the current motion (0 = now, 1 = its end), or a callable
    motion -> absolute time; `goal` a number or a callable motion, t -> goal.
    """
    motion = methods.plan(method, start, steps[0][1], limits, [mode])
    check_limits(motion, motion.start_time, method)
    history = [(motion, motion.start_time)]
    scale = max([1.0, abs(start)] + [abs(g) for _, g in steps if not callable(g)])
    for instant, goal in steps[1:]:
        previous = history[-1][1]
        if callable(instant):
            time = instant(motion)
        else:
            time = previous + instant * (motion.end_time - previous)
        time = max(time, previous)
        target = goal(motion, time) if callable(goal) else goal
        new = motion.replanned(time, target)
        assert new.valid_from == time
        # continuous at the instant: the old motion's left limit, the new motion's right limit
        # (the new motion is only defined from its valid_from = time on)
        check_continuity(new, [time], method, scale, before=motion)
        rows = 3 if _jerk_bounded(method) else 2
        gap = np.abs(new.evaluate([time])[:rows, 0] - motion.evaluate([time])[:rows, 0])
        assert np.all(gap <= CONTINUITY * np.array([scale, limits.max_velocity,
                                                    limits.max_acceleration])[:rows]), gap
        events = new.event_times()
        check_continuity(new, events[(events > time) & (events <= new.end_time)], method,
                         scale)
        check_limits(new, time, method)
        after = new.evaluate([new.end_time, new.end_time + 1.0])
        assert np.all(after[0] == target) and np.all(after[1:] == 0.0)
        motion = new
        history.append((motion, time))
    return history


# --- scenarios ----------------------------------------------------------------------------------
def _cruise(motion):
    """Return an instant at full speed: the middle of the cruise of a long move."""
    return motion.start_time + 0.5 * motion.duration


def _here(motion, time):
    return float(motion.evaluate([time])[0][0])


SCENARIOS = {
    'reversal at full speed': [(None, 4.0), (_cruise, 0.0)],
    'goal equal to the current position': [(None, 3.0), (0.3, _here), (0.5, 3.0)],
    'same goal repeated': [(None, 2.0), (0.2, 2.0), (0.3, 2.0), (0.6, 2.0)],
    'double reversal': [(None, 3.0), (0.35, -1.0), (0.3, 2.5), (0.9, 0.5)],
    'replan after the end': [(None, 1.0), (1.5, -0.5)],
    'replan at the very start': [(None, 1.0), (0.0, -1.0), (0.0, 0.7)],
}


@pytest.mark.parametrize('scenario', list(SCENARIOS))
@pytest.mark.parametrize('method', list(CANCELLING))
def test_replanning_keeps_continuity_limits_and_cancellation(method, scenario):
    mode = CANCELLING[method]
    history = run_sequence(method, mode, 0.0, SCENARIOS[scenario])
    residual = stitched_residual(history, mode)
    assert residual < 1e-3 * trapezoid_residual(0.0, 1.3, mode)


@pytest.mark.parametrize('scenario', ['reversal at full speed', 'double reversal',
                                      'goal equal to the current position'])
@pytest.mark.parametrize('method', OTHERS)
def test_replanning_other_methods(method, scenario):
    try:
        run_sequence(method, MODE, 0.0, SCENARIOS[scenario])
    except RuntimeError as error:       # allowed (the polynomial planners may find no fit)
        assert str(error).strip()
        assert methods.parse_method(method)[0] in ('cubic', 'quintic'), error


@pytest.mark.parametrize('profile', ['cubic', 'quintic', 'trapezoid', 'ruckig', 'jerk_limited',
                                     'damped_jerk'])
def test_a_goal_at_the_start_position_when_the_motion_starts(profile):
    """
    Replanned at its first instant back to where it starts: it rests there.

    The cubic too, whose acceleration has already jumped there: its replan used to shrink to a
    zero duration (ValueError: reference breaks must increase strictly).
    """
    motion = methods.MotionPlanner(profile, LIMITS, (MODE,)).plan(0.0, 0.5, 1.0)
    again = motion.replanned(1.0, 0.0)
    times = np.linspace(0.0, again.end_time + 1.0, 2001)
    values = again.evaluate(times)
    assert again.goal == 0.0 and np.all(np.abs(values[0]) <= 1e-12), profile
    assert again.end_time < 1.5  # no long detour


def test_reversal_at_full_speed_really_reverses():
    """The scenario does what it says: full speed when the reversing goal arrives."""
    history = run_sequence('damped_jerk', MODE, 0.0, SCENARIOS['reversal at full speed'])
    (first, _), (second, time) = history
    assert first.evaluate([time])[1][0] == pytest.approx(LIMITS.max_velocity, rel=1e-9)
    assert second.goal == 0.0
    velocities = second.evaluate(np.linspace(time, second.end_time, 2001))[1]
    assert velocities.min() < -0.5 * LIMITS.max_velocity


def test_stitched_residual_detects_an_uncancelled_mode():
    """The residual bound can fail: the same sequence leaves a mode it was not designed for."""
    history = run_sequence('damped_jerk', MODE, 0.0, SCENARIOS['double reversal'])
    other = Mode(4.1, 0.1)
    assert stitched_residual(history, other) > 1e-2 * trapezoid_residual(0.0, 1.3, other)


def test_stitched_residual_of_one_move_is_unaffected_by_a_no_op_replan():
    """Replanning to the same goal changes nothing: identical residual and end."""
    single = run_sequence('ruckig+zvd', MODE, 0.0, [(None, 2.0)])
    again = run_sequence('ruckig+zvd', MODE, 0.0, [(None, 2.0), (0.4, 2.0)])
    assert again[-1][0].end_time == pytest.approx(single[-1][0].end_time, abs=1e-9)
    assert stitched_residual(again, MODE) == pytest.approx(stitched_residual(single, MODE),
                                                           abs=1e-12)


# --- random sequences ---------------------------------------------------------------------------
@_settings(25)
@given(method=st.sampled_from(list(CANCELLING)),
       seed=st.integers(0, 2 ** 32 - 1),
       count=st.integers(1, 5))
def test_random_goal_sequences(method, seed, count):
    rng = random.Random(seed)
    mode = CANCELLING[method]
    steps = [(None, rng.uniform(-3.0, 3.0))]
    for _ in range(count):
        kind = rng.random()
        if kind < 0.15:
            goal = _here
        elif kind < 0.3:
            goal = steps[-1][1] if not callable(steps[-1][1]) else rng.uniform(-3.0, 3.0)
        else:
            goal = rng.uniform(-3.0, 3.0)
        steps.append((rng.uniform(0.0, 1.05), goal))
    history = run_sequence(method, mode, 0.0, steps)
    assert stitched_residual(history, mode) < 1e-3 * trapezoid_residual(0.0, 1.3, mode)


@_settings(15)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_random_sequences_with_position_bounds_and_extreme_limits(seed):
    rng = random.Random(seed)
    limits = JointLimits(10 ** rng.uniform(-1, 1), 10 ** rng.uniform(-1, 1.5),
                         10 ** rng.uniform(0.5, 2.5), -3.0, 3.0)
    mode = Mode(10 ** rng.uniform(-0.3, 1.3), rng.choice([0.0, 0.05, 0.3]))
    method = rng.choice(list(CANCELLING))
    if method == 'jerk_limited':
        mode = Mode(mode.frequency_hz, 0.0)
    steps = [(None, rng.uniform(-3, 3))] + [(rng.uniform(0, 1), rng.uniform(-3, 3))
                                            for _ in range(3)]
    history = run_sequence(method, mode, 0.0, steps, limits)
    first = methods.plan('trapezoid', 0.0, 1.0, limits, [mode])
    reference = stitched_residual([(first, first.start_time)], mode)
    assert stitched_residual(history, mode) < 1e-3 * max(
        reference, 0.1 * limits.max_acceleration / mode.omega ** 2)
