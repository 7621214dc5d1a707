"""
Profiles against independent references (THEORY.md sections 2, 3 and 5).

Every expected value here is computed without the project's simulator or metrics:
- spectra: Gauss-Legendre quadrature of the implemented acceleration, piecewise between the
  motion's event times (cross-checked once with scipy.integrate.quad), against the closed forms
  eq. 9, 11, 15 and 16 of THEORY.md section 2;
- durations and peaks: closed forms of the cubic, quintic and trapezoidal moves;
- the ruckig profile: an independent ruckig call and its Trajectory.at_time;
- residual vibration: the one-mode residual integral below (checked once against
  scipy.signal.lsim), applied to the motion's acceleration and to an independent quintic
  Hermite reconstruction of its samples.

Residual of one mode (derivation)
---------------------------------
The deflection obeys e'' + 2 z w e' + w^2 e = -a(t) (THEORY.md eq. 3), a = q0'' the commanded
acceleration. Its impulse response is g(t) = e^{-s t} sin(wd t) / wd = Im(e^{p t}) / wd with the
pole p = -s + j wd (s = z w). For t after the end t_end of the motion (a = 0 from there on), with
u = t - t_end:

    e(t) = -Im(e^{p u} Z) / wd,     Z = int a(tau) e^{(s - j wd)(tau - t_end)} dtau,

and e' + s e = -Re(e^{p u} Z) (differentiate e^{p u}: p + s = j wd). So the envelope of
THEORY.md section 1, R = sqrt(e^2 + ((e' + s e) / wd)^2), is

    R(t_end + u) = e^{-s u} |Z| / wd,    R at the motion's own end (E convention) = |Z| / wd.

For an undamped mode Z = e^{j w t_end} A(j w) with A the Fourier transform of the acceleration,
so R = |A(j w)| / w = w |Q(j w)| (A = (j w)^2 Q for a rest-to-rest move). A rest-to-rest ruckig
move is a step of height D through boxes of D/v, v/a and a/j (THEORY.md section 5):
Q(j w) = D / (j w) M1 M2 M3 with |M_T(j w)| = |sinc(f T)|, so

    R = w |Q(j w)| = |D sinc(f D / v) sinc(f v / a) sinc(f a / j)|:

THEORY's closed form is the deflection amplitude R itself (the residual of the acceleration's
transform divided by w, i.e. w^1 times the position's transform).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy import integrate, signal

from vibration_shaping_ros.core import methods
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.reference import (polynomial_reference, ruckig_reference,
                                                  trapezoid_pieces)
from vibration_shaping_ros.core.shaped_motion import (LIMIT_TOLERANCE, ReferencePlanner,
                                                      ShapedMotion)
from vibration_shaping_ros.core.smoothing import SmoothingFilter

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(16)
_ONE_SIDED = 1e-9


# --- independent helpers ------------------------------------------------------------------------
def _pieces(motion: ShapedMotion) -> np.ndarray:
    """Start, end and every event time in between: the motion is smooth on each piece."""
    events = np.concatenate([[motion.start_time, motion.end_time], motion.event_times()])
    return np.unique(events[(events >= motion.start_time) & (events <= motion.end_time)])


def _quadrature_nodes(edges: np.ndarray, omega: float) -> tuple:
    """Gauss-Legendre nodes and weights on each piece, split so that omega * h <= 1.5."""
    times, weights = [], []
    for low, high in zip(edges[:-1], edges[1:]):
        count = max(1, int(math.ceil((high - low) * omega / 1.5)))
        cuts = np.linspace(low, high, count + 1)
        left, right = cuts[:-1, None], cuts[1:, None]
        times.append((0.5 * (left + right) + 0.5 * (right - left) * _NODES).ravel())
        weights.append((0.5 * (right - left) * _WEIGHTS).ravel())
    return np.concatenate(times), np.concatenate(weights)


def acceleration_spectrum(motion: ShapedMotion, omegas: np.ndarray) -> np.ndarray:
    """|int a(t) e^{-j w t} dt| of the implemented acceleration, for each w in `omegas`."""
    times, weights = _quadrature_nodes(_pieces(motion), float(np.max(omegas)))
    acceleration = motion.evaluate(times)[2]
    return np.abs((weights * acceleration) @ np.exp(-1j * np.outer(times, omegas)))


def residual(motion: ShapedMotion, mode: Mode, end: float = None) -> float:
    """R = |int a(t) e^{(s - j wd)(t - t_end)} dt| / wd at the motion's end (module docstring)."""
    end = motion.end_time if end is None else end
    s, wd = mode.decay_rate, mode.damped_omega
    times, weights = _quadrature_nodes(_pieces(motion), mode.omega)
    acceleration = motion.evaluate(times)[2]
    return abs(np.sum(weights * acceleration * np.exp((s - 1j * wd) * (times - end)))) / wd


def dense_peaks(motion: ShapedMotion, count: int = 4000) -> tuple:
    """Peak |v|, |a|, |j| on a uniform grid plus every event time and its one-sided limits."""
    events = motion.event_times()
    times = np.concatenate([np.linspace(motion.start_time, motion.end_time, count),
                            events, events - _ONE_SIDED, events + _ONE_SIDED])
    states = motion.evaluate(times)
    return tuple(float(np.max(np.abs(states[k]))) for k in (1, 2, 3))


def filtered_trapezoid(distance: float, velocity: float, acceleration: float,
                       smoothing: SmoothingFilter = None) -> ShapedMotion:
    """Acceleration-limited move (ruckig, jerk inf) through an optional smoothing filter."""
    reference = ruckig_reference((0.0, 0.0, 0.0), distance, velocity, acceleration, math.inf)
    planner = ReferencePlanner('ruckig', velocity, acceleration, math.inf)
    return ShapedMotion(reference, planner, JointLimits(velocity, acceleration, math.inf),
                        smoothing)


def trapezoid_with_shape(distance: float, duration: float, alpha: float,
                         beta: float = 0.0) -> ShapedMotion:
    """
    Build the jerk-limited move of THEORY.md eq. 16 (Ta = alpha T, Tj = beta Ta).

    It is a step through boxes of (1 - alpha) T, alpha (1 - beta) T, alpha beta T; beta = 0 is
    the trapezoid (eq. 12).
    """
    first = (1.0 - alpha) * duration
    jerk_time = alpha * beta * duration
    second = alpha * duration - jerk_time
    velocity = distance / first
    smoothing = SmoothingFilter(jerk_time, 0.0) if beta > 0.0 else None
    return filtered_trapezoid(distance, velocity, velocity / second, smoothing)


def ruckig_trajectory(state, goal: float, velocity: float, acceleration: float,
                      jerk: float) -> Trajectory:
    """Plan with ruckig independently (same library, own call)."""
    request = InputParameter(1)
    request.current_position = [state[0]]
    request.current_velocity = [state[1]]
    request.current_acceleration = [state[2]]
    request.target_position = [goal]
    request.max_velocity = [velocity]
    request.max_acceleration = [acceleration]
    request.max_jerk = [jerk]
    trajectory = Trajectory(1)
    assert Ruckig(1).calculate(request, trajectory) in (Result.Working, Result.Finished)
    return trajectory


def _compare_spectrum(motion: ShapedMotion, duration: float, closed_form) -> None:
    omegas_dimensionless = np.linspace(0.05, 25.0, 700)
    numeric = acceleration_spectrum(motion, 2.0 * math.pi * omegas_dimensionless / duration)
    expected = closed_form(omegas_dimensionless)
    scale = float(np.max(expected))
    away = expected > 1e-3 * scale
    assert away.sum() > 400
    np.testing.assert_allclose(numeric[away], expected[away], rtol=1e-6)
    np.testing.assert_allclose(numeric, expected, rtol=0.0, atol=1e-8 * scale)


# --- spectra (THEORY.md section 2) --------------------------------------------------------------
def test_quadrature_matches_scipy_quad():
    """The Gauss-Legendre spectrum equals scipy.integrate.quad (QAWO) at a few frequencies."""
    motion = trapezoid_with_shape(2.0, 1.7, 0.25, 0.4)
    pieces = _pieces(motion)
    for omega in (0.7, 9.3, 41.0):
        parts = []
        for weight in ('cos', 'sin'):
            parts.append(sum(integrate.quad(lambda t: motion.evaluate(t)[2][0], low, high,
                                            weight=weight, wvar=omega, epsabs=1e-13,
                                            epsrel=1e-12)[0]
                             for low, high in zip(pieces[:-1], pieces[1:])))
        expected = abs(parts[0] - 1j * parts[1])
        assert acceleration_spectrum(motion, np.array([omega]))[0] == pytest.approx(
            expected, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize('distance', [1.0, -0.37])
def test_cubic_spectrum(distance):
    motion = methods.plan('cubic', 0.0, distance, JointLimits(1.0, 3.0, 10.0), [])
    T, P = motion.duration, abs(distance)

    def closed_form(x):
        return 6 * P / (T * np.pi ** 2 * x ** 2) * np.abs(np.sin(np.pi * x)
                                                          - np.pi * x * np.cos(np.pi * x))
    _compare_spectrum(motion, T, closed_form)


@pytest.mark.parametrize('distance', [1.0, -2.5])
def test_quintic_spectrum(distance):
    motion = methods.plan('quintic', 0.0, distance, JointLimits(1.0, 3.0, 10.0), [])
    T, P = motion.duration, abs(distance)

    def closed_form(x):
        return 30 * P / (T * np.pi ** 4 * x ** 4) * np.abs(
            (3 - np.pi ** 2 * x ** 2) * np.sin(np.pi * x) - 3 * np.pi * x * np.cos(np.pi * x))
    _compare_spectrum(motion, T, closed_form)


@pytest.mark.parametrize('alpha', [0.1, 0.25, 0.4, 0.5])
def test_trapezoid_spectrum(alpha):
    P, T = 1.3, 2.1
    motion = trapezoid_with_shape(P, T, alpha)
    assert motion.duration == pytest.approx(T, rel=1e-12)

    def closed_form(x):
        return 2 * P / ((1 - alpha) * alpha * T * np.pi * x) * np.abs(
            np.sin((1 - alpha) * np.pi * x) * np.sin(alpha * np.pi * x))
    _compare_spectrum(motion, T, closed_form)


@pytest.mark.parametrize('beta', [0.1, 0.3, 0.5, 0.7, 0.9])
def test_jerk_limited_spectrum(beta):
    P, T, alpha = 2.0, 1.7, 0.25
    motion = trapezoid_with_shape(P, T, alpha, beta)
    assert motion.duration == pytest.approx(T, rel=1e-12)
    # The box gives Jmax = Amax / Tj (THEORY.md eq. 17) with Amax = P / ((1-alpha) T T2),
    # T2 = alpha (1 - beta) T, Tj = alpha beta T; the eq. 16 form is symmetric in beta and
    # 1 - beta (beta > 1/2 swaps the roles of T2 and Tj).
    ramp, jerk_time = sorted([alpha * (1 - beta) * T, alpha * beta * T], reverse=True)
    amax = P / ((1 - alpha) * T * ramp)
    velocity, acceleration, jerk = dense_peaks(motion)
    assert velocity == pytest.approx(P / ((1 - alpha) * T), rel=1e-12)
    assert acceleration == pytest.approx(amax, rel=1e-9)
    assert jerk == pytest.approx(amax / jerk_time, rel=1e-9)

    def closed_form(x):
        return 2 * P / ((1 - alpha) * (1 - beta) * beta * alpha ** 2 * T * np.pi ** 2 * x ** 2) \
            * np.abs(np.sin((1 - alpha) * np.pi * x) * np.sin(alpha * (1 - beta) * np.pi * x)
                     * np.sin(alpha * beta * np.pi * x))
    _compare_spectrum(motion, T, closed_form)


# --- closed-form durations and peaks ------------------------------------------------------------
@pytest.mark.parametrize('distance, limits', [
    (2.0, JointLimits(1.0, 3.0, 10.0)),     # velocity binds: T = 1.5 D / V
    (0.2, JointLimits(1.0, 3.0, 10.0)),     # acceleration binds: T = sqrt(6 D / A)
    (-5.0, JointLimits(0.3, 0.1, 1.0)),
])
def test_cubic_duration_and_peaks(distance, limits):
    motion = methods.plan('cubic', 0.5, 0.5 + distance, limits, [])
    D, V, A = abs(distance), limits.max_velocity, limits.max_acceleration
    T = max(1.5 * D / V, math.sqrt(6 * D / A))
    assert motion.duration == pytest.approx(T, rel=1e-12)
    velocity, acceleration, jerk, (low, high) = motion.peaks()
    # peaks() samples 256 instants plus events: a peak inside a piece is seen to ~1e-4 only.
    assert velocity == pytest.approx(1.5 * D / T, rel=1e-4)
    assert acceleration == pytest.approx(6 * D / T ** 2, rel=1e-9)
    assert jerk == math.inf
    dense = dense_peaks(motion)
    assert dense[0] == pytest.approx(1.5 * D / T, rel=1e-6)
    assert dense[1] == pytest.approx(6 * D / T ** 2, rel=1e-9)
    assert (low, high) == pytest.approx((min(0.5, 0.5 + distance), max(0.5, 0.5 + distance)))


@pytest.mark.parametrize('distance, limits', [
    (2.0, JointLimits(1.0, 3.0, 100.0)),    # velocity binds
    (0.2, JointLimits(1.0, 3.0, 100.0)),    # acceleration binds
    (0.2, JointLimits(1.0, 3.0, 5.0)),      # jerk binds
    (-7.0, JointLimits(0.5, 0.2, 0.05)),
])
def test_quintic_duration_and_peaks(distance, limits):
    motion = methods.plan('quintic', 0.0, distance, limits, [])
    D = abs(distance)
    V, A, J = limits.as_tuple()
    T = max(15 * D / (8 * V), math.sqrt(10 * D / (math.sqrt(3) * A)), (60 * D / J) ** (1 / 3))
    assert motion.duration == pytest.approx(T, rel=1e-12)
    expected = (15 * D / (8 * T), 10 * D / (math.sqrt(3) * T ** 2), 60 * D / T ** 3)
    assert dense_peaks(motion) == pytest.approx(expected, rel=1e-6)
    assert motion.peaks()[:3] == pytest.approx(expected, rel=1e-4)   # sampled (see cubic)
    assert not motion.limit_violations()


def test_quintic_reference_polynomial_is_eq_10():
    """q(t) = D (10 x^3 - 15 x^4 + 6 x^5), x = t / T (eq. 10), pointwise."""
    D = 1.7
    reference = polynomial_reference((0.0, 0.0, 0.0), D, JointLimits(1.0, 3.0, 100.0), 5)
    T = reference.end_time
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(reference.evaluate(x * T), D * (10 * x ** 3 - 15 * x ** 4
                                                               + 6 * x ** 5), atol=1e-13)


@pytest.mark.parametrize('distance, velocity, acceleration', [
    (2.0, 1.0, 3.0),      # with cruise
    (10.0, 0.4, 0.05),    # with cruise, long ramps
    (0.2, 1.0, 3.0),      # triangular
    (-0.01, 2.0, 0.5),    # triangular
])
def test_trapezoid_duration_and_peaks(distance, velocity, acceleration):
    limits = JointLimits(velocity, acceleration, math.inf)
    motion = methods.plan('trapezoid', 1.0, 1.0 + distance, limits, [])
    P = abs(distance)
    if P * acceleration >= velocity ** 2:           # reaches Vmax: cruise
        T = P / velocity + velocity / acceleration
        Ta = velocity / acceleration
        peak_velocity = velocity
    else:                                           # triangular: alpha = 1/2
        T = 2 * math.sqrt(P / acceleration)
        Ta = T / 2
        peak_velocity = math.sqrt(P * acceleration)
    assert motion.duration == pytest.approx(T, rel=1e-9)
    alpha = Ta / T
    # eq. 12-13: Amax = P / (alpha (1 - alpha) T^2)
    assert acceleration == pytest.approx(P / (alpha * (1 - alpha) * T ** 2), rel=1e-9)
    v, a, j, _ = motion.peaks()
    # (peaks() samples 1 ns either side of an event, not the event itself)
    assert (v, a) == pytest.approx((peak_velocity, acceleration), rel=1e-8)
    assert j == math.inf
    assert dense_peaks(motion)[:2] == pytest.approx((peak_velocity, acceleration), rel=1e-9)
    assert motion.evaluate([motion.end_time, motion.end_time + 1.0])[0].tolist() == [
        1.0 + distance] * 2


# --- ruckig ------------------------------------------------------------------------------------
@pytest.mark.parametrize('state, goal, limits', [
    ((0.0, 0.0, 0.0), 1.0, (0.77, 2.9, 13.0)),
    ((0.0, 0.0, 0.0), -0.05, (0.77, 2.9, 13.0)),      # jerk-only, no cruise
    ((0.3, 0.5, -1.0), 2.0, (1.0, 3.0, 20.0)),        # from a moving state
    ((0.0, 1.4, 0.0), 0.2, (1.0, 3.0, 20.0)),         # above Vmax: brake profile first
    ((0.0, 0.0, 4.0), -1.0, (1.0, 3.0, 20.0)),        # above Amax: brake profile first
    ((0.0, 0.3, 0.0), 1.0, (0.77, 2.9, math.inf)),    # acceleration-limited
])
def test_ruckig_reference_equals_ruckig_at_time(state, goal, limits):
    trajectory = ruckig_trajectory(state, goal, *limits)
    reference = ruckig_reference(state, goal, *limits, start_time=0.25)
    assert reference.end_time - 0.25 == pytest.approx(trajectory.duration, rel=1e-12, abs=1e-12)
    times = np.linspace(0.0, trajectory.duration, 997)
    expected = np.array([[x[0] for x in trajectory.at_time(t)] for t in times]).T
    actual = reference.derivatives(times + 0.25, 3)
    scale = (max(1.0, abs(goal)), limits[0], limits[1])
    for order in range(2 if math.isinf(limits[2]) else 3):
        np.testing.assert_allclose(actual[order], expected[order], rtol=0,
                                   atol=1e-9 * scale[order])
    assert reference.evaluate(reference.end_time + 1.0) == goal


@pytest.mark.parametrize('distance, velocity, acceleration', [
    (1.0, 0.77, 2.9), (-1.0, 0.77, 2.9),      # with cruise
    (0.05, 0.77, 2.9), (-0.05, 0.77, 2.9),    # triangle
    (0.77 ** 2 / 2.9, 0.77, 2.9),             # at the boundary: the cruise vanishes
    (3.0, 2.0, 1.0), (1e-6, 3.0, 12.0), (5.0, 0.1, 40.0)])
def test_trapezoid_pieces_equal_ruckig_without_jerk_limit(distance, velocity, acceleration):
    # The closed form the jerk tuning uses, against an independent ruckig call (jerk = inf).
    start, begin = 0.4, 7.5
    breaks, rows = trapezoid_pieces(start, start + distance, velocity, acceleration, begin)
    trajectory = ruckig_trajectory((start, 0.0, 0.0), start + distance, velocity,
                                   acceleration, math.inf)
    assert breaks[0] == begin
    assert breaks[-1] - begin == pytest.approx(trajectory.duration, rel=1e-12, abs=1e-15)
    assert np.all(np.diff(breaks) > 0.0)
    assert len(rows) == len(breaks) - 1
    # position, velocity and acceleration inside every piece: ruckig's at those instants
    scale = (max(1.0, abs(distance)), velocity, acceleration)
    for k, row in enumerate(rows):
        for fraction in (0.001, 0.5, 0.999):  # (not at a break: ruckig's side there is its own)
            local = fraction * (breaks[k + 1] - breaks[k])
            state = (row[0] + row[1] * local + row[2] * local ** 2,
                     row[1] + 2.0 * row[2] * local, 2.0 * row[2])
            expected = [x[0] for x in trajectory.at_time(breaks[k] + local - begin)]
            for order in range(3):
                assert state[order] == pytest.approx(expected[order], rel=1e-9,
                                                     abs=1e-9 * scale[order])
    assert trapezoid_pieces(start, start, velocity, acceleration, begin) is None


@pytest.mark.parametrize('distance, limits', [
    (1.0, JointLimits(0.77, 2.9, 13.0)), (-0.05, JointLimits(0.77, 2.9, 13.0)),
    (3.0, JointLimits(2.0, 1.0, 100.0))])
def test_ruckig_method_equals_ruckig_at_time(distance, limits):
    motion = methods.plan('ruckig', 0.4, 0.4 + distance, limits, [], start_time=1.0)
    trajectory = ruckig_trajectory((0.4, 0.0, 0.0), 0.4 + distance, *limits.as_tuple())
    assert motion.duration == pytest.approx(trajectory.duration, rel=1e-12)
    times = np.linspace(0.0, trajectory.duration, 501)
    expected = np.array([[x[0] for x in trajectory.at_time(t)] for t in times]).T
    np.testing.assert_allclose(motion.evaluate(times + 1.0)[:3], expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize('distance, limits', [
    (1.0, (0.77, 2.9, 13.0)), (0.1, (0.77, 2.9, 13.0)), (0.01, (0.77, 2.9, 13.0)),
    (3.0, (2.0, 1.0, 100.0)), (-2.0, (1.3, 2.2, 7.7))])
@pytest.mark.parametrize('frequency', [0.37, 1.3, 2.9, 7.1, 23.0])
def test_ruckig_undamped_residual_closed_form(distance, limits, frequency):
    """
    Check R = |D sinc(f D/v) sinc(f v/a) sinc(f a/j)| (module docstring).

    v and a are the peaks ruckig reaches: v at mid-move (the profile is symmetric), a at a phase
    boundary.
    """
    motion = methods.plan('ruckig', 0.0, distance, JointLimits(*limits), [])
    trajectory = ruckig_trajectory((0.0, 0.0, 0.0), distance, *limits)
    v = abs(trajectory.at_time(trajectory.duration / 2)[1][0])
    boundaries = np.cumsum(list(trajectory.profiles[0][0].t))
    a = max(abs(trajectory.at_time(t)[2][0]) for t in boundaries)
    D, j = abs(distance), limits[2]
    expected = D * abs(np.sinc(frequency * D / v) * np.sinc(frequency * v / a)
                       * np.sinc(frequency * a / j))
    actual = residual(motion, Mode(frequency, 0.0))
    assert actual == pytest.approx(expected, rel=1e-7, abs=1e-11 * D)


# --- jerk-limited residual table (THEORY.md section 3) -------------------------------------------
def test_residual_formula_matches_lsim():
    """
    Check R = |Z| / wd against an lsim simulation of e'' + 2 z w e' + w^2 e = -a.

    The mode is chosen with Td = 1 s so that every break of the (piecewise-linear) acceleration
    falls on the uniform lsim grid: first-order hold is then exact.
    """
    z = 0.1
    mode = Mode(1.0 / math.sqrt(1 - z * z), z)
    motion = filtered_trapezoid(8.0, 2.0, 1.0, SmoothingFilter(mode.damped_period, 0.0))
    assert motion.end_time == pytest.approx(7.0, abs=1e-12)
    step = 1e-3
    times = np.arange(0.0, 7.0 + step / 2, step)
    w, s, wd = mode.omega, mode.decay_rate, mode.damped_omega
    system = signal.StateSpace([[0, 1], [-w * w, -2 * z * w]], [[0], [-1]], np.eye(2),
                               np.zeros((2, 1)))
    _, _, states = signal.lsim(system, motion.evaluate(times)[2], times)
    e, de = states[-1]
    envelope = math.hypot(e, (de + s * e) / wd)
    assert residual(motion, mode, end=times[-1]) == pytest.approx(envelope, rel=1e-6)
    assert envelope > 1e-3


@pytest.mark.parametrize('damping, percent', [(0.05, 4.29), (0.1, 7.41), (0.2, 11.27),
                                              (0.3, 13.08)])
@pytest.mark.parametrize('frequency', [1.0, 7.0])
def test_jerk_limited_residual_table(damping, percent, frequency):
    """
    Check the jerk-limited residual as % of the trapezoid's (E convention, Tj = Td).

    Same Vmax and Amax; long accelerating phase (Ta = 10 Td) and cruise, so Ta >= Tj and
    cruise >= Tj hold.
    """
    mode = Mode(frequency, damping)
    Td = mode.damped_period
    velocity, acceleration = 1.0 / Td, 0.1 / Td ** 2         # Ta = 10 Td
    distance = 40.0 * Td * velocity                          # cruise = 30 Td
    trapezoid = filtered_trapezoid(distance, velocity, acceleration)
    jerk_limited = filtered_trapezoid(distance, velocity, acceleration, SmoothingFilter(Td, 0.0))
    assert jerk_limited.duration == pytest.approx(trapezoid.duration + Td, rel=1e-12)
    ratio = 100.0 * residual(jerk_limited, mode) / residual(trapezoid, mode)
    assert ratio == pytest.approx(percent, abs=0.006)


# --- cancellation on the continuous trajectory and after sampling -------------------------------
_GRID_DAMPING = (0.0, 0.02, 0.05, 0.1, 0.2, 0.3)
_GRID_FREQUENCY = (0.5, 1.0, 3.0, 10.0, 25.0, 40.0)
_GRID_LIMITS = JointLimits(0.77, 2.9, 1e4)   # breaks not on multiples of the periods
_CANCELLING = ('damped_jerk', 'jerk_limited', 'ruckig+zv', 'ruckig+mzv', 'ruckig+zvd')


def _cancelling_methods(damping):
    return [m for m in _CANCELLING if damping == 0.0 or m != 'jerk_limited']


def _trapezoid_residual(mode):
    reference = residual(methods.plan('trapezoid', 0.0, 1.0, _GRID_LIMITS, [mode]), mode)
    # Guard against a trapezoid that cancels the mode by accident (it would make the bound moot).
    assert reference > 0.1 * _GRID_LIMITS.max_acceleration / mode.omega ** 2
    return reference


@pytest.mark.parametrize('damping', _GRID_DAMPING)
@pytest.mark.parametrize('frequency', _GRID_FREQUENCY)
def test_design_mode_cancelled_continuous(damping, frequency):
    mode = Mode(frequency, damping)
    bound = 1e-3 * _trapezoid_residual(mode)
    for method in _cancelling_methods(damping):
        motion = methods.plan(method, 0.0, 1.0, _GRID_LIMITS, [mode], start_time=0.00437)
        assert residual(motion, mode) < bound, method


_HERMITE_NODES, _HERMITE_WEIGHTS = np.polynomial.legendre.leggauss(8)


def hermite_residual(motion: ShapedMotion, mode: Mode, rate: float) -> float:
    """
    Return the residual of the motion sampled at `rate` and rebuilt by quintic Hermite.

    Samples p, v, a at k / rate; between samples the quintic Hermite interpolant (as a
    joint_trajectory_controller does); R at the first sample after the motion's end. The
    acceleration is a cubic on each interval: 8-point Gauss is exact for the polynomial part.
    """
    h = 1.0 / rate
    first = math.floor(motion.start_time / h) - 1
    last = math.ceil(motion.end_time / h) + 1
    samples = h * np.arange(first, last + 1)
    p, v, a = motion.evaluate(samples)[:3]
    # p(u) = p0 + v0 u + a0 u^2 / 2 + c3 u^3 + c4 u^4 + c5 u^5 meeting (p1, v1, a1) at u = h.
    rhs = np.vstack([p[1:] - p[:-1] - v[:-1] * h - a[:-1] * h ** 2 / 2,
                     v[1:] - v[:-1] - a[:-1] * h,
                     a[1:] - a[:-1]])
    matrix = np.array([[h ** 3, h ** 4, h ** 5],
                       [3 * h ** 2, 4 * h ** 3, 5 * h ** 4],
                       [6 * h, 12 * h ** 2, 20 * h ** 3]])
    c3, c4, c5 = np.linalg.solve(matrix, rhs)
    u = 0.5 * h * (1.0 + _HERMITE_NODES)
    acceleration = (a[:-1, None] + 6 * c3[:, None] * u + 12 * c4[:, None] * u ** 2
                    + 20 * c5[:, None] * u ** 3)
    times = samples[:-1, None] + u
    s, wd = mode.decay_rate, mode.damped_omega
    z = np.sum(0.5 * h * _HERMITE_WEIGHTS * acceleration
               * np.exp((s - 1j * wd) * (times - samples[-1])))
    return abs(z) / wd


def test_hermite_reconstruction_is_exact_on_a_quintic():
    """The reconstruction reproduces a quintic move exactly (its samples define it)."""
    motion = methods.plan('quintic', 0.0, 1.0, _GRID_LIMITS, [], start_time=0.0)
    mode = Mode(3.0, 0.1)
    rate = 1.0 / (motion.end_time / 40)      # end time on the sample grid
    h = 1.0 / rate
    last_sample = h * (math.ceil(motion.end_time / h) + 1)
    assert hermite_residual(motion, mode, rate) == pytest.approx(
        residual(motion, mode, end=last_sample), rel=1e-9)


@pytest.mark.parametrize('rate', [100.0, 1000.0])
@pytest.mark.parametrize('damping', _GRID_DAMPING)
def test_design_mode_cancelled_after_sampling(rate, damping):
    for frequency in _GRID_FREQUENCY:
        if frequency >= rate / 10.0:
            continue
        mode = Mode(frequency, damping)
        bound = 1e-3 * _trapezoid_residual(mode)
        for method in _cancelling_methods(damping):
            motion = methods.plan(method, 0.0, 1.0, _GRID_LIMITS, [mode], start_time=0.00437)
            assert hermite_residual(motion, mode, rate) < bound, (method, frequency)


def test_residual_checks_can_fail():
    """
    Check that the bound is meaningful.

    A mistuned damped-jerk profile (THEORY: designed for z = 0.1, run on an undamped mode)
    leaves about 10 %, far above 0.1 %.
    """
    design, actual = Mode(3.0, 0.1), Mode(3.0 * math.sqrt(0.99), 0.0)   # same damped period
    motion = methods.plan('damped_jerk', 0.0, 1.0, _GRID_LIMITS, [design])
    trapezoid = methods.plan('trapezoid', 0.0, 1.0, _GRID_LIMITS, [design])
    ratio = residual(motion, actual) / residual(trapezoid, actual)
    assert 0.03 < ratio < 0.3


# --- damped-jerk jerk factor --------------------------------------------------------------------
@pytest.mark.parametrize('damping, factor', [(0.05, 1.166), (0.1, 1.349), (0.2, 1.775),
                                             (0.3, 2.294)])
def test_damped_jerk_factor(damping, factor):
    mode = Mode(2.0, damping)
    smoothing = SmoothingFilter.for_mode(mode, 1)
    assert smoothing.jerk_factor == pytest.approx(factor, abs=6e-4)
    # k = s Tj / (1 - e^{-s Tj}) with Tj = Td (THEORY.md section 3)
    s_tj = mode.decay_rate * mode.damped_period
    assert smoothing.jerk_factor == pytest.approx(s_tj / -math.expm1(-s_tj), rel=1e-12)
    # Unconstrained (huge max_jerk) long move: m = 1, Amax kept, peak jerk k Amax / Tj.
    limits = JointLimits(1.0, 0.5, 1e9)
    motion = methods.plan('damped_jerk', 0.0, 10.0, limits, [mode])
    assert motion.smoothing.length == pytest.approx(mode.damped_period, rel=1e-12)
    assert motion.smoothing.decay == pytest.approx(mode.decay_rate, rel=1e-12)
    jerk = dense_peaks(motion)[2]
    box_jerk = limits.max_acceleration / mode.damped_period
    assert jerk / box_jerk == pytest.approx(factor, abs=6e-4)
    # the jerk is a decaying exponential over each jerk phase: e^{-s Tj} lower at its end
    tj = mode.damped_period
    start_jerk = motion.evaluate([1e-9, tj - 1e-9])[3]
    assert start_jerk[1] / start_jerk[0] == pytest.approx(math.exp(-s_tj), rel=1e-6)


# --- jerk-limit tuning --------------------------------------------------------------------------
def _fits(motion, jerk_limit):
    """Peak jerk within the limit, to the library's relative tolerance LIMIT_TOLERANCE."""
    return dense_peaks(motion, 1500)[2] <= jerk_limit * (1 + LIMIT_TOLERANCE)


def _largest_acceleration(distance, velocity, acceleration, smoothing, jerk_limit):
    """
    Find by brute force the largest reference acceleration (to 1e-7) that holds the jerk limit.

    The peak jerk is that of the filtered motion. Starts from the linear guess (exact when the
    jerk phases do not overlap), then bisects.
    """
    def fits(value):
        return _fits(filtered_trapezoid(distance, velocity, value, smoothing), jerk_limit)

    jerk = dense_peaks(filtered_trapezoid(distance, velocity, acceleration, smoothing), 1500)[2]
    if jerk <= jerk_limit * (1 + LIMIT_TOLERANCE):
        return acceleration
    low, high = 0.0, acceleration
    guess = acceleration * jerk_limit / jerk
    if fits(guess):
        low = guess
        if not fits(guess * (1 + 1e-7)):
            return guess
    else:
        high = guess
    while high - low > 1e-7 * high:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if fits(middle) else (low, middle)
    return low


@pytest.mark.parametrize('distance, limits, mode', [
    (10.0, JointLimits(1.0, 1.0, 2.0), Mode(1.0, 0.1)),
    (10.0, JointLimits(1.0, 1.0, 0.5), Mode(1.0, 0.1)),
    (10.0, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.2)),
    (0.3, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.0)),
    (0.05, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.2)),    # short: phases overlap
    (1.0, JointLimits(1.0, 3.0, 3.0), Mode(3.0, 0.05)),
])
def test_jerk_limited_picks_smallest_periods(distance, limits, mode):
    motion = methods.plan('jerk_limited', 0.0, distance, limits, [mode])
    periods = motion.smoothing.length / mode.damped_period
    m = int(round(periods))
    assert periods == pytest.approx(m, rel=1e-12) and m >= 1
    assert motion.smoothing.decay == 0.0
    assert motion.planner.max_acceleration == limits.max_acceleration
    V, A, J = limits.as_tuple()
    assert _fits(filtered_trapezoid(distance, V, A, SmoothingFilter(m * mode.damped_period)), J)
    if m > 1:
        assert not _fits(filtered_trapezoid(distance, V, A,
                                            SmoothingFilter((m - 1) * mode.damped_period)), J)


def _brute_force_damped_jerk(distance, limits, mode, max_periods=6):
    V, A, J = limits.as_tuple()
    options = []
    for m in range(1, max_periods + 1):
        smoothing = SmoothingFilter.for_mode(mode, m, damped=True)
        acceleration = _largest_acceleration(distance, V, A, smoothing, J)
        duration = filtered_trapezoid(distance, V, acceleration, smoothing).duration
        options.append((duration, m, acceleration))
    return options


@pytest.mark.parametrize('distance, limits, mode, winner', [
    (10.0, JointLimits(1.0, 1.0, 0.5), Mode(1.0, 0.1), 'lower'),   # lower Amax wins
    (30.0, JointLimits(3.0, 1.0, 0.9), Mode(1.0, 0.1), 'longer'),  # m = 2 wins
    (10.0, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.2), 'lower'),
    (10.0, JointLimits(1.0, 1.0, 2.0), Mode(1.0, 0.1), 'none'),    # jerk limit inactive
])
def test_damped_jerk_picks_fastest_long_moves(distance, limits, mode, winner):
    """Long moves (no phase overlap): Amax = Jmax Tj / k is exact, so the choice is exact."""
    motion = methods.plan('damped_jerk', 0.0, distance, limits, [mode])
    options = _brute_force_damped_jerk(distance, limits, mode)
    best = min(options)
    # (the brute force accepts jerks up to the library's tolerance LIMIT_TOLERANCE over the limit)
    assert motion.duration == pytest.approx(best[0], rel=2 * LIMIT_TOLERANCE)
    m = int(round(motion.smoothing.length / mode.damped_period))
    assert m == best[1]
    assert motion.planner.max_acceleration == pytest.approx(best[2], rel=2 * LIMIT_TOLERANCE)
    assert _fits(motion, limits.max_jerk)
    lowered = best[2] < limits.max_acceleration * (1 - 1e-5)
    assert winner == {(1, True): 'lower', (1, False): 'none'}.get((m, lowered), 'longer')


@pytest.mark.parametrize('distance, limits, mode', [
    (0.3, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.2)),
    (0.05, JointLimits(1.0, 3.0, 5.0), Mode(2.0, 0.2)),
    (0.5, JointLimits(2.0, 4.0, 6.0), Mode(1.5, 0.3)),
])
def test_damped_jerk_short_moves_near_fastest(distance, limits, mode):
    """
    Check short moves (phases overlap).

    The planner searches the acceleration numerically (to 1e-4); it must hold the jerk limit
    and be within 0.05 % of the brute-force fastest.
    """
    motion = methods.plan('damped_jerk', 0.0, distance, limits, [mode])
    assert _fits(motion, limits.max_jerk)
    best = min(_brute_force_damped_jerk(distance, limits, mode, max_periods=3))
    # (the brute force bisects the acceleration to 1e-7: it is that close to the fastest)
    assert best[0] * (1 - 1e-6) <= motion.duration <= best[0] * 1.0005
