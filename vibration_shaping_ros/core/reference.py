"""
Reference motions: piecewise polynomials in time that already honour the kinematic limits.

A reference is the first stage of every method (reference -> smoothing filter -> shaper ->
samples). It is stored exactly, as position polynomials on consecutive time intervals, so the
filters downstream can be applied in closed form. Before its first break the reference rests at
its first position, after its last break at its final position (final velocity and acceleration
are zero).

Families planned here:
- `ruckig_reference`: time-optimal from any state (position, velocity, acceleration) to a goal at
  rest, with ruckig; `max_jerk = inf` gives the acceleration-limited (trapezoidal velocity) move.
- `polynomial_reference`: the cubic (eq. 6) and quintic (eq. 10) moves of the paper, with the
  shortest duration that respects the limits.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from .limits import JointLimits

DEGREE = 5
"""Highest polynomial degree stored for a piece (quintic)."""

State = Tuple[float, float, float]
"""(position, velocity, acceleration)."""

# _DERIVATIVE[k] maps ascending coefficients c_0..c_5 to those of the k-th derivative:
# derivative_coefficients = coefficients @ _DERIVATIVE[k].
_DERIVATIVE = np.zeros((DEGREE + 1, DEGREE + 1, DEGREE + 1))
for _k in range(DEGREE + 1):
    for _i in range(_k, DEGREE + 1):
        _DERIVATIVE[_k, _i, _i - _k] = math.factorial(_i) / math.factorial(_i - _k)
_POWERS = np.arange(DEGREE + 1)


def derivatives_at(coefficients: np.ndarray, local: np.ndarray, orders: int) -> np.ndarray:
    """
    Evaluate derivatives 0..orders-1 of polynomials at `local`.

    `coefficients` (n, DEGREE + 1) are ascending, `local` (n,); the result is (orders, n)
    (or (orders,) for one polynomial, `coefficients` (DEGREE + 1,) and a scalar `local`).
    """
    local = np.asarray(local, dtype=float)
    powers = np.empty(local.shape + (DEGREE + 1,))
    powers[..., 0] = 1.0
    for power in range(1, DEGREE + 1):  # (products: faster than pow, within an ulp of it)
        powers[..., power] = powers[..., power - 1] * local
    return np.einsum('...i,...i->...', coefficients @ _DERIVATIVE[:orders], powers)


@dataclass(frozen=True)
class PiecewiseReference:
    """
    Position q(t) = origin + sum_i c[j, i] (t - breaks[j])^i on [breaks[j], breaks[j+1]].

    `breaks` are absolute times (s), strictly increasing; `coefficients` has shape
    (len(breaks) - 1, DEGREE + 1), ascending powers, positions relative to `origin`.
    `final`, if given, is the exact position from the last break on (the goal; the last
    polynomial reaches it only up to rounding).
    """

    breaks: np.ndarray
    coefficients: np.ndarray
    origin: float = 0.0
    final: Optional[float] = None

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=float)
        coefficients = np.asarray(self.coefficients, dtype=float).reshape(-1, DEGREE + 1)
        if breaks.ndim != 1 or len(breaks) != len(coefficients) + 1:
            raise ValueError('breaks must have one entry more than there are pieces')
        # (array methods: numpy's function wrappers cost more than these small checks)
        if not (np.isfinite(breaks).all() and np.isfinite(coefficients).all()):
            raise ValueError('reference breaks and coefficients must be finite')
        if (breaks[1:] <= breaks[:-1]).any():
            raise ValueError('reference breaks must increase strictly')
        if self.final is not None:
            if not math.isfinite(self.final):
                raise ValueError('reference final position must be finite')
            object.__setattr__(self, 'final', float(self.final))
        object.__setattr__(self, 'breaks', breaks)
        object.__setattr__(self, 'coefficients', coefficients)

    def __reduce__(self) -> Tuple[type, Tuple[object, ...]]:
        """Pickle as plain lists: half the time of arrays (references cross processes)."""
        return (PiecewiseReference,
                (self.breaks.tolist(), self.coefficients.tolist(), self.origin, self.final))

    @classmethod
    def at_rest(cls, position: float, time: float) -> 'PiecewiseReference':
        """Return a reference resting at `position`, with one short constant piece from `time`."""
        return cls(np.array([time, time + 1e-3]), np.zeros((1, DEGREE + 1)), float(position),
                   float(position))

    @property
    def start_time(self) -> float:
        """First break (s)."""
        return float(self.breaks[0])

    @property
    def end_time(self) -> float:
        """Last break (s): the reference rests at its final position from here on."""
        return float(self.breaks[-1])

    @property
    def final_position(self) -> float:
        """Position after the last break."""
        if self.final is not None:
            return self.final
        width = self.breaks[-1] - self.breaks[-2]
        return self.origin + float(np.polynomial.polynomial.polyval(width,
                                                                    self.coefficients[-1]))

    @property
    def first_position(self) -> float:
        """Position before the first break."""
        return self.origin + float(self.coefficients[0, 0])

    def evaluate(self, times: ArrayLike, order: int = 0) -> np.ndarray:
        """
        Return the `order`-th derivative (0..DEGREE) at `times` (s), exact.

        The reference is at rest outside the breaks.
        """
        return self.derivatives(times, order + 1)[order]

    def derivatives(self, times: ArrayLike, orders: int = 4) -> np.ndarray:
        """
        Return derivatives 0..orders-1 at `times` (s): shape (orders, n).

        The reference is at rest outside the breaks.
        """
        times = np.asarray(times, dtype=float)
        index = np.clip(np.searchsorted(self.breaks, times, side='right') - 1,
                        0, len(self.coefficients) - 1)
        local = np.clip(times, self.breaks[0], self.breaks[-1]) - self.breaks[index]
        values = derivatives_at(self.coefficients[index], local, orders)
        outside = (times < self.breaks[0]) | (times > self.breaks[-1])
        values[1:] = np.where(outside, 0.0, values[1:])
        values[0] += self.origin
        if self.final is not None:
            values[0] = np.where(times >= self.breaks[-1], self.final, values[0])
        return values

    def state(self, time: float) -> State:
        """(position, velocity, acceleration) at `time`, right-continuous."""
        return tuple(float(value) for value in self.derivatives(time, 3))

    def time_scaled(self, factor: float) -> 'PiecewiseReference':
        """
        Return q(t0 + factor (t - t0)), t0 the first break: the same path, `factor` x as fast.

        Velocity, acceleration and jerk scale by factor, factor^2 and factor^3.
        """
        if not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f'time scaling factor must be finite and > 0, got {factor!r}')
        start = self.breaks[0]
        return PiecewiseReference(start + (self.breaks - start) / factor,
                                  self.coefficients * factor ** _POWERS, self.origin,
                                  self.final)

    def truncated_before(self, time: float) -> 'PiecewiseReference':
        """
        Return the pieces up to `time`.

        The last piece is cut there, or a resting piece is added after the end; `time` must
        exceed the first break.
        """
        if time <= self.breaks[0]:
            raise ValueError(f'cannot truncate at {time} before the first break {self.breaks[0]}')
        if time > self.breaks[-1]:
            rest = np.eye(1, DEGREE + 1) * (self.final_position - self.origin)
            return PiecewiseReference(np.append(self.breaks, time),
                                      np.vstack([self.coefficients, rest]), self.origin,
                                      self.final)
        keep = int(np.searchsorted(self.breaks, time, side='left'))
        return PiecewiseReference(np.append(self.breaks[:keep], time),
                                  self.coefficients[:keep], self.origin)

    def followed_by(self, other: 'PiecewiseReference') -> 'PiecewiseReference':
        """
        Return this reference up to `other.start_time`, then `other`.

        `other` is re-expressed on our origin.
        """
        head = self.truncated_before(other.start_time) if other.start_time > self.start_time \
            else None
        tail = other.coefficients.copy()
        tail[:, 0] += other.origin - self.origin
        if head is None:
            return PiecewiseReference(other.breaks, tail, self.origin, other.final)
        return PiecewiseReference(np.concatenate([head.breaks, other.breaks[1:]]),
                                  np.vstack([head.coefficients, tail]), self.origin,
                                  other.final)

    def dropped_before(self, time: float) -> 'PiecewiseReference':
        """Without the pieces that end before `time` (keeps at least the last piece)."""
        drop = int(min(np.searchsorted(self.breaks, time, side='right') - 1,
                       len(self.coefficients) - 1))
        if drop <= 0:
            return self
        return PiecewiseReference(self.breaks[drop:], self.coefficients[drop:], self.origin,
                                  self.final)


def _pieces_from_phases(start: float, durations: ArrayLike, positions: ArrayLike,
                        velocities: ArrayLike, accelerations: ArrayLike,
                        jerks: ArrayLike) -> Tuple[list, list]:
    """Constant-jerk phases (absolute start positions) -> breaks and coefficient rows."""
    breaks, rows = [], []
    time = start
    for duration, p, v, a, j in zip(durations, positions, velocities, accelerations, jerks):
        # Far from t = 0 (ROS times, ~1.8e9 s: 0.24 us apart) a phase shorter than the
        # spacing of the times would end where it starts: skip it as a negligible one.
        if duration <= 1e-12 or time + duration <= time:
            continue
        breaks.append(time)
        rows.append([p, v, a / 2.0, j / 6.0, 0.0, 0.0])
        time += duration
    breaks.append(time)
    return breaks, rows


def ruckig_pieces(state: State, goal: float, max_velocity: float, max_acceleration: float,
                  max_jerk: float, start_time: float = 0.0
                  ) -> Optional[Tuple[List[float], List[List[float]]]]:
    """
    Return the breaks and pieces of ruckig's time-optimal move, or None at rest already.

    Each piece is [p, v, a / 2, j / 6, 0, 0] (ascending coefficients, absolute position p) on
    [breaks[k], breaks[k + 1]]: what ruckig_reference stores (before pinning the goal), for
    callers that only need the breaks and the accelerations. Raises RuntimeError if ruckig
    finds no trajectory.
    """
    position, velocity, acceleration = (float(x) for x in state)
    infinite_jerk = math.isinf(max_jerk)
    if abs(goal - position) < 1e-12 and abs(velocity) < 1e-12 and abs(acceleration) < 1e-12:
        return None
    request = InputParameter(1)
    request.current_position = [position]
    request.current_velocity = [velocity]
    request.current_acceleration = [0.0 if infinite_jerk else acceleration]
    request.target_position = [float(goal)]
    request.target_velocity = [0.0]
    request.target_acceleration = [0.0]
    request.max_velocity = [float(max_velocity)]
    request.max_acceleration = [float(max_acceleration)]
    request.max_jerk = [float(max_jerk)]
    trajectory = Trajectory(1)
    try:
        result = Ruckig(1).calculate(request, trajectory)
    except RuckigError as error:
        raise RuntimeError(f'ruckig rejected the move from {state} to {goal}: '
                           f'{str(error).strip()}') from None
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f'ruckig found no trajectory ({result}) from {state} to {goal}')
    profile = trajectory.profiles[0][0]
    phases = []
    for part in (profile.brake, profile):
        count = len(part.t)
        accelerations = list(part.a)[:count]
        jerks = [0.0] * count if infinite_jerk else list(part.j)[:count]
        phases.append((list(part.t), list(part.p)[:count], list(part.v)[:count],
                       accelerations, jerks))
    breaks: List[float] = []
    rows: List[List[float]] = []
    time = start_time
    for durations, p, v, a, j in phases:
        part_breaks, part_rows = _pieces_from_phases(time, durations, p, v, a, j)
        if part_rows:
            breaks = breaks[:-1] + part_breaks
            rows += part_rows
            time = part_breaks[-1]
    return (breaks, rows) if rows else None


def trapezoid_pieces(start: float, goal: float, max_velocity: float, max_acceleration: float,
                     start_time: float = 0.0) -> Optional[Tuple[List[float], List[List[float]]]]:
    """
    Return the breaks and pieces of the rest-to-rest move without a jerk limit, or None.

    The time-optimal acceleration-limited move in closed form: accelerate at
    `max_acceleration` to v = min(`max_velocity`, sqrt(d a)), cruise, brake (a triangle when
    the cruise vanishes). The pieces are ruckig_pieces' (the same move, to rounding; negligible
    phases skipped by the same rule) without a ruckig call: the jerk tuning tries many
    accelerations. None at rest already.
    """
    distance = float(goal) - float(start)
    if abs(distance) < 1e-12:
        return None
    acceleration = math.copysign(float(max_acceleration), distance)
    peak = min(float(max_velocity), math.sqrt(abs(distance) * float(max_acceleration)))
    ramp = peak / float(max_acceleration)
    cruise = abs(distance) / peak - ramp
    if cruise <= 1e-12:
        cruise = 0.0  # a triangle (the phase is skipped as a negligible one)
    velocity = acceleration * ramp
    ramped = float(start) + 0.5 * velocity * ramp
    breaks, rows = _pieces_from_phases(start_time, [ramp, cruise, ramp],
                                       [float(start), ramped, ramped + velocity * cruise],
                                       [0.0, velocity, velocity],
                                       [acceleration, 0.0, -acceleration], [0.0, 0.0, 0.0])
    return (breaks, rows) if rows else None


def ruckig_reference(state: State, goal: float, max_velocity: float, max_acceleration: float,
                     max_jerk: float, start_time: float = 0.0) -> PiecewiseReference:
    """
    Plan the time-optimal move from `state` to rest at `goal` (ruckig), stored exactly.

    `max_jerk = inf` plans the acceleration-limited move (piecewise-constant acceleration; from
    rest in closed form, trapezoid_pieces). Raises RuntimeError if ruckig finds no trajectory.
    """
    if math.isinf(max_jerk) and float(state[1]) == 0.0 and float(state[2]) == 0.0:
        pieces = trapezoid_pieces(state[0], goal, max_velocity, max_acceleration, start_time)
    else:
        pieces = ruckig_pieces(state, goal, max_velocity, max_acceleration, max_jerk,
                               start_time)
    if pieces is None:
        return PiecewiseReference.at_rest(goal, start_time)
    breaks, rows = pieces
    position = float(state[0])
    for row in rows:
        row[0] -= position
    # The final piece's end point is ruckig's target up to rounding; pin it (and, exactly, the
    # position from the end on). (Horner's rule, as numpy's polyval evaluates it.)
    width = breaks[-1] - breaks[-2]
    end = 0.0
    for coefficient in reversed(rows[-1]):
        end = coefficient + end * width
    rows[-1][0] += goal - (position + end)
    return PiecewiseReference(np.array(breaks), np.array(rows), position, float(goal))


def _boundary_polynomial(state: State, goal: float, duration: float,
                         degree: int) -> np.ndarray:
    """
    Return the ascending coefficients of the cubic or quintic from `state` to rest at `goal`.

    Coefficients are relative to the start position; the polynomial leaves `state` and reaches
    `goal` at rest after `duration` (the cubic ignores the start acceleration and the end
    acceleration).
    """
    p0, v0, a0 = state
    distance, T = goal - p0, duration
    if degree == 3:
        c2 = (3.0 * distance - 2.0 * v0 * T) / T ** 2
        c3 = (-2.0 * distance + v0 * T) / T ** 3
        return np.array([0.0, v0, c2, c3, 0.0, 0.0])
    c3 = (20.0 * distance - (12.0 * v0 + 3.0 * a0 * T) * T) / (2.0 * T ** 3)
    c4 = (-30.0 * distance + (16.0 * v0 + 3.0 * a0 * T) * T) / (2.0 * T ** 4)
    c5 = (12.0 * distance - (6.0 * v0 + a0 * T) * T) / (2.0 * T ** 5)
    return np.array([0.0, v0, a0 / 2.0, c3, c4, c5])


def _polynomial_peaks(coefficients: np.ndarray, duration: float) -> Tuple[float, float, float]:
    """Peak |v|, |a|, |j| of one polynomial piece, from the roots of the next derivative."""
    peaks = []
    for order in (1, 2, 3):
        derivative = coefficients @ _DERIVATIVE[order]
        candidates = [0.0, duration]
        slope = np.polynomial.polynomial.polyder(derivative)
        if np.any(slope != 0.0):
            roots = np.polynomial.polynomial.polyroots(np.trim_zeros(slope, 'b'))
            candidates += [r.real for r in roots if abs(r.imag) < 1e-9 and 0 < r.real < duration]
        peaks.append(float(np.max(np.abs(np.polynomial.polynomial.polyval(candidates,
                                                                          derivative)))))
    return tuple(peaks)


def polynomial_reference(state: State, goal: float, limits: JointLimits, degree: int,
                         start_time: float = 0.0) -> PiecewiseReference:
    """
    Plan the cubic (degree 3) or quintic (degree 5) move to rest at `goal`.

    The move is the shortest that holds the limits. From rest the durations are closed forms
    (cubic: peak velocity 1.5 D/T, peak acceleration 6 D/T^2; quintic: 15 D/(8 T),
    10 D/(sqrt(3) T^2), peak jerk 60 D/T^3). From a moving state the shortest feasible duration
    is found by bisection on exact peaks.

    The cubic's acceleration jumps at both ends: its jerk is unbounded there and the jerk limit
    is not honoured (only velocity and acceleration are).
    """
    if degree not in (3, 5):
        raise ValueError(f'polynomial degree must be 3 or 5, got {degree}')
    position, velocity, acceleration = (float(x) for x in state)
    distance = abs(goal - position)
    # (the cubic does not match the acceleration: at the goal with no velocity it has nothing
    # to move, and its bisection below would shrink to a zero duration)
    resting = abs(velocity) < 1e-12 and (degree == 3 or abs(acceleration) < 1e-12)
    if distance < 1e-12 and resting:
        return PiecewiseReference.at_rest(goal, start_time)
    vmax, amax, jmax = limits.as_tuple()

    def feasible(duration: float) -> bool:
        peaks = _polynomial_peaks(_boundary_polynomial(state, goal, duration, degree),
                                  duration)
        jerk_ok = degree == 3 or peaks[2] <= jmax * (1 + 1e-9)
        return peaks[0] <= vmax * (1 + 1e-9) and peaks[1] <= amax * (1 + 1e-9) and jerk_ok

    if abs(velocity) < 1e-12 and abs(acceleration) < 1e-12:
        if degree == 3:
            duration = max(1.5 * distance / vmax, math.sqrt(6.0 * distance / amax))
        else:
            duration = max(15.0 * distance / (8.0 * vmax),
                           math.sqrt(10.0 * distance / (math.sqrt(3.0) * amax)),
                           (60.0 * distance / jmax) ** (1.0 / 3.0))
    else:
        high = max(distance / vmax, abs(velocity) / amax, 1e-3)
        for _ in range(60):
            if feasible(high):
                break
            high *= 2.0
        else:
            raise RuntimeError(f'no {degree}-degree move from {state} to {goal} holds the limits')
        low = 0.0
        for _ in range(60):
            middle = 0.5 * (low + high)
            low, high = (low, middle) if feasible(middle) else (middle, high)
        duration = high
    coefficients = _boundary_polynomial(state, goal, duration, degree)
    return PiecewiseReference(np.array([start_time, start_time + duration]),
                              coefficients[None, :], position, float(goal))
