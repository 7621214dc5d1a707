"""Tests of the motion metrics against closed forms derived here, independently."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq
import scipy.signal

from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.metrics import (
    default_step, evaluate_motion, limits_ok, MethodReport, peak_deflection, peaks,
    residual_amplitude, residual_percent, settle_time, simulate_motion)


class QuinticMotion:
    """Rest-to-rest quintic of `duration` s from `start_position` to `goal`."""

    def __init__(self, start_time, duration, start_position, goal):
        self.start_time = float(start_time)
        self.end_time = float(start_time + duration)
        self.duration = float(duration)
        self.start_position = float(start_position)
        self.goal = float(goal)

    def evaluate(self, times):
        t = np.asarray(times, dtype=float)
        d, big_t = self.goal - self.start_position, self.duration
        s = np.clip((t - self.start_time) / big_t, 0.0, 1.0)
        inside = (t > self.start_time) & (t < self.end_time)
        return np.vstack([
            self.start_position + d * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5),
            d / big_t * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4),
            d / big_t ** 2 * (60 * s - 180 * s ** 2 + 120 * s ** 3),
            np.where(inside, d / big_t ** 3 * (60 - 360 * s + 360 * s ** 2), 0.0)])

    def event_times(self):
        return np.array([self.start_time, self.end_time])


class TrapezoidMotion:
    """Acceleration-limited rest-to-rest move: acceleration steps dA_i at t_i."""

    def __init__(self, start_time, start_position, goal, vmax, amax):
        distance = goal - start_position
        sign = math.copysign(1.0, distance)
        ta = vmax / amax
        if abs(distance) < vmax * ta:
            ta = math.sqrt(abs(distance) / amax)
        tc = abs(distance) / (amax * ta) - ta
        self.start_time = float(start_time)
        self.start_position = float(start_position)
        self.goal = float(goal)
        self.step_times = start_time + np.array([0.0, ta, ta + tc, 2 * ta + tc])
        self.steps = sign * amax * np.array([1.0, -1.0, -1.0, 1.0])
        self.end_time = float(self.step_times[-1])
        self.accel_time = ta

    def evaluate(self, times):
        t = np.asarray(times, dtype=float)
        u = np.maximum(np.subtract.outer(t, self.step_times), 0.0)
        on = np.subtract.outer(t, self.step_times) >= 0.0
        return np.vstack([self.start_position + (u ** 2 / 2) @ self.steps, u @ self.steps,
                          on @ self.steps, np.zeros_like(t)])

    def event_times(self):
        return self.step_times.copy()


def step_response(mode, tau):
    """Return e and e' of e'' + 2 z w e' + w^2 e = -H(t) (unit step of q0''), tau >= 0."""
    w, s, wd = mode.omega, mode.decay_rate, mode.damped_omega
    tau = np.maximum(tau, 0.0)
    decay = np.exp(-s * tau)
    e = -(1.0 - decay * (np.cos(wd * tau) + s / wd * np.sin(wd * tau))) / w ** 2
    rate = -decay * np.sin(wd * tau) / wd
    return e, rate


def trapezoid_deflection(modes, gammas, motion, t):
    """Exact e(t), e'(t) of a trapezoid move: a sum of step responses per mode."""
    e = np.zeros_like(t)
    rate = np.zeros_like(t)
    for mode, gamma in zip(modes, gammas):
        for da, ti in zip(motion.steps, motion.step_times):
            de, drate = step_response(mode, t - ti)
            e += gamma * da * de
            rate += gamma * da * drate
    return e, rate


def envelope(mode, e, rate):
    return math.hypot(e, (rate + mode.decay_rate * e) / mode.damped_omega)


def quintic_spectral_zero():
    """First Omega > 0 where the quintic's acceleration spectrum vanishes (THEORY eq. 11)."""
    def g(x):
        return (3 - math.pi ** 2 * x ** 2) * math.sin(math.pi * x) \
            - 3 * math.pi * x * math.cos(math.pi * x)
    return brentq(g, 2.0, 3.5)


def test_trapezoid_residual_matches_sum_of_step_responses():
    mode = Mode(2.0, 0.05)
    axis = FlexibleAxis.from_modes([mode])
    motion = TrapezoidMotion(0.2, 0.1, 0.6, vmax=0.5, amax=2.0)
    e, rate = trapezoid_deflection([mode], [1.0], motion, np.array([motion.end_time]))
    expected = envelope(mode, e[0], rate[0])
    assert expected > 1e-4
    fine = residual_amplitude(axis, motion, step=mode.damped_period / 2000)
    assert fine == pytest.approx(expected, rel=1e-6)
    # the default grid (Td / 64) only blurs the acceleration jumps a little
    assert residual_amplitude(axis, motion) == pytest.approx(expected, rel=1e-2)


def test_undamped_trapezoid_residual_matches_acceleration_spectrum():
    mode = Mode(1.3, 0.0)
    axis = FlexibleAxis.from_modes([mode])
    motion = TrapezoidMotion(0.0, 0.0, 0.8, vmax=0.6, amax=1.5)
    big_t = motion.end_time - motion.start_time
    alpha = motion.accel_time / big_t
    omega = mode.frequency_hz * big_t
    q2 = 2 * 0.8 / ((1 - alpha) * alpha * big_t * math.pi * omega) * abs(
        math.sin((1 - alpha) * math.pi * omega) * math.sin(alpha * math.pi * omega))
    # after the move e = -(1/w) int sin(w (t - s)) a(s) ds: amplitude |Q''(w)| / w
    got = residual_amplitude(axis, motion, step=1e-4)
    assert got == pytest.approx(q2 / mode.omega, rel=1e-6)


def test_quintic_at_spectral_zero_leaves_no_residual():
    mode = Mode(2.0, 0.0)
    axis = FlexibleAxis.from_modes([mode])
    cancel = QuinticMotion(0.0, quintic_spectral_zero() / mode.frequency_hz, 0.0, 0.5)
    other = QuinticMotion(0.0, 1.2 * cancel.duration, 0.0, 0.5)
    r_other = residual_amplitude(axis, other)
    assert r_other > 1e-4
    assert residual_amplitude(axis, cancel) < 1e-9 * r_other
    assert residual_percent(axis, cancel, other) < 1e-6


def test_residual_percent_conventions():
    mode = Mode(1.5, 0.1)
    axis = FlexibleAxis.from_modes([mode])
    slow = TrapezoidMotion(0.0, 0.0, 0.5, vmax=0.4, amax=1.0)
    fast = TrapezoidMotion(0.0, 0.0, 0.5, vmax=0.7, amax=3.0)
    ends = []
    for motion in (slow, fast):
        e, rate = trapezoid_deflection([mode], [1.0], motion, np.array([motion.end_time]))
        ends.append(envelope(mode, e[0], rate[0]))
    step = mode.damped_period / 2000
    pct_e = residual_percent(axis, slow, fast, 'E', step=step)
    assert pct_e == pytest.approx(100 * ends[0] / ends[1], rel=1e-6)
    late = max(slow.end_time, fast.end_time)
    s = mode.decay_rate
    expected_s = 100 * ends[0] * math.exp(-s * (late - slow.end_time)) / (
        ends[1] * math.exp(-s * (late - fast.end_time)))
    assert slow.end_time > fast.end_time
    pct_s = residual_percent(axis, slow, fast, 'S', step=step)
    assert pct_s == pytest.approx(expected_s, rel=1e-6)
    assert pct_s > pct_e                              # the slow move is charged its delay
    assert residual_percent(axis, fast, fast, 's') == pytest.approx(100.0, rel=1e-12)
    with pytest.raises(ValueError):
        residual_percent(axis, slow, fast, 'X')


def last_exceedance(t, e, tolerance):
    above = np.flatnonzero(np.abs(e) > tolerance)
    return t[above[-1]] if len(above) else None


def test_settle_time_damped_mode_against_bound_and_dense_closed_form():
    mode = Mode(2.0, 0.05)
    axis = FlexibleAxis.from_modes([mode])
    motion = TrapezoidMotion(0.5, 0.0, 0.4, vmax=0.5, amax=2.0)
    e_end, rate_end = trapezoid_deflection([mode], [1.0], motion, np.array([motion.end_time]))
    r_end = envelope(mode, e_end[0], rate_end[0])
    tolerance = r_end / 20
    step = 1e-4
    got = settle_time(axis, motion, tolerance, step=step)
    duration = motion.end_time - motion.start_time
    bound = math.log(r_end / tolerance) / mode.decay_rate   # R_end e^{-s t} = tol
    assert duration + bound - mode.damped_period <= got <= duration + bound + 1e-9
    t = np.arange(motion.start_time, motion.end_time + bound + 0.01, 1e-5)
    e, _ = trapezoid_deflection([mode], [1.0], motion, t)
    expected = last_exceedance(t, e, tolerance) - motion.start_time
    assert got == pytest.approx(expected, abs=2e-5)


def test_settle_time_two_damped_modes_against_dense_closed_form():
    modes = [Mode(1.2, 0.03), Mode(3.7, 0.08)]
    gammas = [1.0, 0.6]
    axis = FlexibleAxis.from_modes(modes, gammas)
    motion = TrapezoidMotion(0.0, 0.2, -0.3, vmax=0.8, amax=4.0)
    t = np.arange(0.0, 40.0, 1e-5)
    e, _ = trapezoid_deflection(modes, gammas, motion, t)
    tolerance = 0.02 * np.max(np.abs(e))
    expected = last_exceedance(t, e, tolerance)
    assert expected > motion.end_time
    assert settle_time(axis, motion, tolerance, step=1e-4) == pytest.approx(expected, abs=2e-5)


def test_settle_time_undamped_zero_residual_is_the_last_excursion_in_the_move():
    mode = Mode(2.0, 0.0)
    axis = FlexibleAxis.from_modes([mode])
    motion = QuinticMotion(0.3, quintic_spectral_zero() / mode.frequency_hz, 1.0, 0.4)
    t = np.linspace(motion.start_time, motion.end_time, 400001)
    w = mode.omega
    system = (np.array([[0.0, 1.0], [-w * w, 0.0]]), np.array([[0.0], [-1.0]]),
              np.array([[1.0, 0.0]]), np.array([[0.0]]))
    _, e, _ = scipy.signal.lsim(system, motion.evaluate(t)[2], t - t[0])
    peak = np.max(np.abs(e))
    assert abs(e[-1]) < 1e-6 * peak
    tolerance = 0.3 * peak
    expected = last_exceedance(t, e, tolerance) - motion.start_time
    assert expected < motion.duration - 0.05
    # settled when the move arrives; the last excursion itself without requiring arrival
    assert settle_time(axis, motion, tolerance) == pytest.approx(motion.duration, abs=1e-12)
    got = settle_time(axis, motion, tolerance, require_arrival=False)
    assert got == pytest.approx(expected, abs=1e-5)
    near_peak = last_exceedance(t, e, 0.999 * peak) - motion.start_time
    assert settle_time(axis, motion, 0.999 * peak, require_arrival=False) \
        == pytest.approx(near_peak, abs=1e-5)
    # a tolerance above every excursion: settled when the move arrives
    assert settle_time(axis, motion, 1.01 * peak) == pytest.approx(motion.duration, abs=1e-12)
    assert peak_deflection(axis, motion) == pytest.approx(peak, rel=1e-9)


def test_settle_time_is_infinite_for_a_lasting_undamped_residual():
    axis = FlexibleAxis.from_modes([Mode(1.3, 0.0)])
    motion = TrapezoidMotion(0.0, 0.0, 0.8, vmax=0.6, amax=1.5)
    residual = residual_amplitude(axis, motion)
    assert settle_time(axis, motion, 0.5 * residual) == math.inf
    assert settle_time(axis, motion, 2.0 * residual) < math.inf
    with pytest.raises(ValueError):
        settle_time(axis, motion, 0.0)


def test_simulate_motion_grid_and_free_decay_tail():
    mode = Mode(5.0, 0.02)
    axis = FlexibleAxis.from_modes([mode])
    assert default_step(axis) == pytest.approx(min(1e-3, mode.damped_period / 64))
    motion = QuinticMotion(0.25, 0.3337, 0.0, 0.2)
    response = simulate_motion(axis, motion, t_after=0.5)
    motion_times = response.times[:response.end_index + 1]
    assert motion_times[0] == motion.start_time
    assert motion_times[-1] == motion.end_time
    np.testing.assert_allclose(np.diff(motion_times)[:-1], response.step, rtol=1e-9)
    assert 0 < motion_times[-1] - motion_times[-2] <= response.step * (1 + 1e-9)
    # tail: the same as simulating the actuator at rest
    tail = response.times[response.end_index:]
    rest = np.zeros_like(tail)
    again = axis.simulate(tail, rest + motion.goal, rest, rest, x0=response.end_state)
    np.testing.assert_allclose(response.deflection[response.end_index:], again.deflection,
                               rtol=0, atol=1e-12 * np.max(np.abs(response.deflection)))
    assert tail[-1] == pytest.approx(motion.end_time + 0.5)


def test_peaks_and_limits_of_a_quintic():
    motion = QuinticMotion(1.0, 0.6, 0.1, 0.4)
    d, big_t = 0.3, 0.6
    found = peaks(motion)
    assert found.velocity == pytest.approx(1.875 * d / big_t, rel=1e-7)
    assert found.acceleration == pytest.approx(10 / math.sqrt(3) * d / big_t ** 2, rel=1e-6)
    assert found.jerk == pytest.approx(60 * d / big_t ** 3, rel=1e-7)
    assert found.min_position == pytest.approx(0.1)
    assert found.max_position == pytest.approx(0.4)
    loose = JointLimits(1.0, 5.0, 100.0, min_position=0.0, max_position=0.5)
    check = limits_ok(motion, loose)
    assert check and check.ok and check.failed == ()
    ok, failed = limits_ok(motion, JointLimits(0.9, 4.7, 80.0, max_position=0.39))
    assert not ok
    assert failed == ('velocity', 'acceleration', 'jerk', 'max_position')
    assert not limits_ok(motion, JointLimits(1.0, 5.0, 100.0, min_position=0.11))
    # exactly at the limit passes within rtol
    exact = JointLimits(1.875 * d / big_t, 10 / math.sqrt(3) * d / big_t ** 2,
                        60 * d / big_t ** 3)
    assert limits_ok(motion, exact)


def test_peaks_and_limits_of_a_trapezoid():
    motion = TrapezoidMotion(0.0, 0.0, -1.0, vmax=0.5, amax=2.0)
    found = peaks(motion)
    assert found.velocity == pytest.approx(0.5, rel=1e-9)
    assert found.acceleration == pytest.approx(2.0, rel=1e-12)
    assert found.jerk == math.inf                      # acceleration jumps
    assert limits_ok(motion, JointLimits(0.5, 2.0, math.inf))
    ok, failed = limits_ok(motion, JointLimits(0.5, 2.0, 1e6))
    assert not ok and failed == ('jerk',)


def test_evaluate_motion_report():
    mode = Mode(2.0, 0.05)
    axis = FlexibleAxis.from_modes([mode])
    motion = QuinticMotion(0.0, 0.9, 0.0, 0.4)
    reference = TrapezoidMotion(0.0, 0.0, 0.4, vmax=0.6, amax=2.0)
    limits = JointLimits(1.0, 3.0, math.inf)
    report = evaluate_motion(axis, motion, 1e-4, reference, limits)
    assert isinstance(report, MethodReport)
    assert report.duration_s == pytest.approx(0.9)
    assert report.settle_time_s == pytest.approx(settle_time(axis, motion, 1e-4))
    assert report.residual_m == pytest.approx(residual_amplitude(axis, motion))
    assert report.residual_pct_E == pytest.approx(residual_percent(axis, motion, reference))
    assert report.residual_pct_S == pytest.approx(
        residual_percent(axis, motion, reference, 'S'))
    assert report.peak_velocity == pytest.approx(1.875 * 0.4 / 0.9, rel=1e-7)
    assert report.limits_ok is True
    bare = evaluate_motion(axis, motion, 1e-4)
    assert math.isnan(bare.residual_pct_E) and math.isnan(bare.residual_pct_S)
    assert bare.limits_ok is None
