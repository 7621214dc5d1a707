"""
Figures of merit of a motion on a flexible axis: residual, settle time, peaks, limits.

A motion is any object with `evaluate(times) -> ndarray (4, n)` (position, velocity,
acceleration, jerk at absolute times), `start_time`, `end_time`, `start_position`, `goal` and
`event_times()` (instants where a derivative may jump); before `start_time` and after
`end_time` it rests. The axis is a `FlexibleAxis`; the motion is sampled on a uniform grid,
rebuilt by quintic Hermite interpolation and simulated exactly (see flexible_axis.py).

Units: time in s, positions in the joint's unit (m or rad), percentages in %.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterator, Optional, Protocol, Tuple

import numpy as np
from scipy.optimize import brentq

from .flexible_axis import FlexibleAxis
from .limits import JointLimits

MAX_STEP = 1e-3
"""Longest default simulation step (s)."""

SAMPLES_PER_PERIOD = 64
"""Default simulation steps per smallest damped period."""

_CHUNK = 1 << 15
"""Samples per chunk when scanning a long free decay."""


class Motion(Protocol):
    """What the metrics need from a motion (e.g. `ShapedMotion`)."""

    start_time: float
    end_time: float
    start_position: float
    goal: float

    def evaluate(self, times: np.ndarray) -> np.ndarray:
        """Rows position, velocity, acceleration, jerk at absolute times (s)."""

    def event_times(self) -> np.ndarray:
        """Instants (s) where a derivative may jump."""


@dataclass(frozen=True)
class MotionResponse:
    """
    Exact deflection of an axis along a motion, sampled on a grid.

    `times`, `deflection`, `deflection_rate` cover the motion and `t_after` s of free decay;
    `states` and `samples` (rows p, v, a) cover the motion grid only, whose last index is
    `end_index` (time `end_time`); `end_state` is the state at `end_time`; `step` is the grid
    step (s).
    """

    times: np.ndarray
    deflection: np.ndarray
    deflection_rate: np.ndarray
    states: np.ndarray
    samples: np.ndarray
    end_index: int
    end_time: float
    end_state: np.ndarray
    step: float


@dataclass(frozen=True)
class Peaks:
    """Largest |velocity|, |acceleration|, |jerk| (inf where a lower derivative jumps)."""

    velocity: float
    acceleration: float
    jerk: float
    min_position: float
    max_position: float


@dataclass(frozen=True)
class LimitCheck:
    """Outcome of `limits_ok`: truthy when every limit holds; unpacks as (ok, failed)."""

    ok: bool
    failed: Tuple[str, ...]
    peaks: Peaks

    def __bool__(self) -> bool:
        """Return True when no limit failed."""
        return self.ok

    def __iter__(self) -> Iterator[object]:
        """Unpack as `ok, failed = limits_ok(...)`."""
        return iter((self.ok, self.failed))


@dataclass(frozen=True)
class MethodReport:
    """The figures the CLI prints for one motion (s, unit, %, unit/s, unit/s^2, unit/s^3)."""

    duration_s: float
    settle_time_s: float
    residual_m: float
    residual_pct_E: float
    residual_pct_S: float
    peak_velocity: float
    peak_acceleration: float
    peak_jerk: float
    limits_ok: Optional[bool]


# --------------------------------------------------------------------- simulation
def default_step(axis: FlexibleAxis) -> float:
    """Return the default grid step (s): min(1 ms, smallest damped period / 64)."""
    smallest = float(np.min(2.0 * math.pi / axis.damped_omegas))
    return min(MAX_STEP, smallest / SAMPLES_PER_PERIOD)


def _grid(start: float, end: float, step: float) -> np.ndarray:
    """Uniform grid from `start` with `step`, ending exactly at `end` (no sliver step)."""
    span = end - start
    if span <= 0.0:
        return np.array([start])
    count = max(1, int(math.ceil(span / step - 1e-9)))
    grid = start + np.arange(count) * step
    return np.append(grid, end)


def simulate_motion(axis: FlexibleAxis, motion: Motion, step: Optional[float] = None,
                    t_after: float = 0.0) -> MotionResponse:
    """
    Sample the motion's (p, v, a) every `step` s from start_time and simulate exactly.

    After end_time the actuator rests; `t_after` s of free decay are added (closed form).
    """
    step = default_step(axis) if step is None else float(step)
    if not (step > 0.0 and math.isfinite(step)):
        raise ValueError(f'step must be finite and > 0, got {step!r}')
    start, end = float(motion.start_time), float(motion.end_time)
    if not end >= start:
        raise ValueError(f'motion ends ({end}) before it starts ({start})')
    times = _grid(start, end, step)
    samples = np.asarray(motion.evaluate(times), dtype=float)[:3]
    result = axis.simulate(times, samples[0], samples[1], samples[2], keep_states=True)
    all_times, e, rate = result.times, result.deflection, result.deflection_rate
    if t_after > 0.0:
        tau = _grid(0.0, float(t_after), step)[1:]
        e_after, rate_after = axis.free_response(result.state, tau)
        all_times = np.concatenate([all_times, end + tau])
        e = np.concatenate([e, e_after])
        rate = np.concatenate([rate, rate_after])
    return MotionResponse(times=all_times, deflection=e, deflection_rate=rate,
                          states=result.states, samples=samples, end_index=len(times) - 1,
                          end_time=end, end_state=result.state, step=step)


# --------------------------------------------------------------------- residual
def residual_amplitude(axis: FlexibleAxis, motion: Motion,
                       step: Optional[float] = None) -> float:
    """Sum over modes of the envelope R_k at end_time (unit); exact for one mode."""
    response = simulate_motion(axis, motion, step)
    return float(np.sum(axis.residual_envelope(response.end_state)))


def residual_percent(axis: FlexibleAxis, motion: Motion, reference_motion: Motion,
                     convention: str = 'E', step: Optional[float] = None) -> float:
    """
    Residual of `motion` in % of that of `reference_motion`.

    'E': each at its own end_time. 'S': both at the later end_time, each envelope decaying
    freely (R_k e^{-s_k dt}) from its own end. inf when the reference has no residual.
    """
    convention = str(convention).upper()
    if convention not in ('E', 'S'):
        raise ValueError(f"convention must be 'E' or 'S', got {convention!r}")
    return _percent(axis, simulate_motion(axis, motion, step),
                    simulate_motion(axis, reference_motion, step), convention)


def _percent(axis: FlexibleAxis, own: MotionResponse, ref: MotionResponse,
             convention: str) -> float:
    """Residual percentage from two simulated responses ('E' or 'S')."""
    if convention == 'E':
        num = float(np.sum(axis.residual_envelope(own.end_state)))
        den = float(np.sum(axis.residual_envelope(ref.end_state)))
    else:
        common = max(own.end_time, ref.end_time)
        num = float(axis.free_decay_bound(own.end_state, common - own.end_time))
        den = float(axis.free_decay_bound(ref.end_state, common - ref.end_time))
    if den == 0.0:
        return 0.0 if num == 0.0 else math.inf
    return 100.0 * num / den


# --------------------------------------------------------------------- settle time
def _bound_horizon(axis: FlexibleAxis, state: np.ndarray, tolerance: float) -> float:
    """Delay (s) after which the free-decay bound stays <= tolerance (inf if never)."""
    env = axis.residual_envelope(state)
    decay = axis.decay_rates
    if float(np.sum(env)) <= tolerance:
        return 0.0
    persistent = float(np.sum(env[decay <= 0.0]))
    if persistent >= tolerance:
        return math.inf
    damped = decay > 0.0
    total = float(np.sum(env[damped]))
    high = float(np.max(np.log(total / (tolerance - persistent)) / decay[damped]))
    high = high * (1.0 + 1e-6) + 1e-12
    return brentq(lambda dt: float(axis.free_decay_bound(state, dt)) - tolerance, 0.0, high,
                  xtol=1e-14, rtol=4 * np.finfo(float).eps)


def _last_crossing(times: np.ndarray, values: np.ndarray, rates: np.ndarray,
                   tolerance: float, value_at, rate_at) -> Optional[float]:
    """
    Last instant after which |e| <= tolerance on [times[0], times[-1]], or None.

    `values`/`rates` are e and e' at `times`; `value_at(t)` and `rate_at(t)` evaluate them
    exactly in between. Extrema between samples are found from sign changes of e'. The last
    sample is taken to satisfy |e| <= tolerance.
    """
    above = np.flatnonzero(np.abs(values) > tolerance)
    last = int(above[-1]) if len(above) else -1
    start = max(last, 0)
    seg_rates = rates[start:]
    change = np.flatnonzero((seg_rates[:-1] * seg_rates[1:] <= 0.0)
                            & (seg_rates[:-1] != seg_rates[1:])) + start
    steps = np.diff(times)
    exceed: Optional[Tuple[float, int]] = None
    for j in change[::-1]:
        slack = steps[j] * max(abs(rates[j]), abs(rates[j + 1]))
        if max(abs(values[j]), abs(values[j + 1])) + slack <= tolerance:
            continue
        t_lo, t_hi = float(times[j]), float(times[j + 1])
        if rates[j] == 0.0:
            t_peak = t_lo
        elif rates[j + 1] == 0.0:
            t_peak = t_hi
        else:
            t_peak = brentq(rate_at, t_lo, t_hi, xtol=1e-15 * max(1.0, abs(t_hi)))
        if abs(value_at(t_peak)) > tolerance:
            exceed = (t_peak, j + 1)
            break
    if exceed is None:
        if last < 0:
            return None
        exceed = (float(times[last]), last + 1)
    t_from, i_next = exceed
    if i_next >= len(times):
        return float(times[-1])
    t_to = float(times[i_next])
    if not t_to > t_from:
        return t_to
    return brentq(lambda t: abs(value_at(t)) - tolerance, t_from, t_to,
                  xtol=1e-15 * max(1.0, abs(t_to)))


def _last_crossing_free(axis: FlexibleAxis, state: np.ndarray, tolerance: float,
                        horizon: float) -> Optional[float]:
    """Last delay in [0, horizon] s after which the free |e| stays <= tolerance, or None."""
    dtau = float(np.min(2.0 * math.pi / axis.damped_omegas)) / SAMPLES_PER_PERIOD
    count = max(1, int(math.ceil(horizon / dtau)))

    def value_at(tau: float) -> float:
        return float(axis.free_response(state, tau)[0])

    def rate_at(tau: float) -> float:
        return float(axis.free_response(state, tau)[1])

    hi = count
    while hi > 0:
        lo = max(0, hi - _CHUNK)
        tau = np.minimum(np.arange(lo, hi + 1) * dtau, horizon)
        e, rate = axis.free_response(state, tau)
        if hi == count:
            e[-1] = 0.0                       # the bound holds at the horizon
        found = _last_crossing(tau, e, rate, tolerance, value_at, rate_at)
        if found is not None:
            return found
        hi = lo
    return None


def settle_time(axis: FlexibleAxis, motion: Motion, tolerance: float,
                step: Optional[float] = None, require_arrival: bool = True) -> float:
    """
    Time (s) from start_time until the motion has arrived and |e| <= tolerance for good.

    With `require_arrival=False`, only |e| counts (the last excursion may be inside the
    move). inf when undamped modes keep a residual envelope of at least `tolerance`.
    """
    tolerance = float(tolerance)
    if not (tolerance > 0.0 and math.isfinite(tolerance)):
        raise ValueError(f'tolerance must be finite and > 0, got {tolerance!r}')
    return _settle(axis, float(motion.start_time), simulate_motion(axis, motion, step),
                   tolerance, require_arrival)


def settle_delay(axis: FlexibleAxis, state: np.ndarray, tolerance: float) -> float:
    """
    Delay (s) after the actuator comes to rest in `state` until |e| <= tolerance for good.

    0 if |e| never exceeds the tolerance in the free decay, inf if undamped modes keep an
    envelope of at least `tolerance`.
    """
    horizon = _bound_horizon(axis, state, tolerance)
    if horizon == 0.0 or math.isinf(horizon):
        return horizon
    found = _last_crossing_free(axis, state, tolerance, horizon)
    return 0.0 if found is None else found


def _settle(axis: FlexibleAxis, start: float, response: MotionResponse, tolerance: float,
            require_arrival: bool) -> float:
    """Settle time (s) of a simulated response from `start` (s)."""
    end = response.end_time
    delay = settle_delay(axis, response.end_state, tolerance)
    if delay > 0.0:
        return end + delay - start
    if require_arrival:
        return end - start
    crossing = _last_crossing_motion(axis, response, tolerance)
    return 0.0 if crossing is None else crossing - start


def _motion_evaluators(axis: FlexibleAxis, response: MotionResponse):
    """Exact e(t) and e'(t) inside the motion grid (piecewise Hermite, exact step)."""
    times = response.times[:response.end_index + 1]
    samples = response.samples

    def state_at(t: float) -> np.ndarray:
        j = int(np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 2))
        h = times[j + 1] - times[j]
        return axis.state_within(response.states[j], h, tuple(samples[:, j]),
                                 tuple(samples[:, j + 1]), min(max(t - times[j], 0.0), h))

    def value_at(t: float) -> float:
        return float(axis.deflection(state_at(t)))

    def rate_at(t: float) -> float:
        return float(axis.deflection_rate(state_at(t)))

    return value_at, rate_at


def _last_crossing_motion(axis: FlexibleAxis, response: MotionResponse,
                          tolerance: float) -> Optional[float]:
    """Last instant (s) during the motion after which |e| <= tolerance, or None."""
    n = response.end_index + 1
    if n < 2:
        return None
    value_at, rate_at = _motion_evaluators(axis, response)
    values = response.deflection[:n]
    if abs(values[-1]) > tolerance:
        return response.end_time
    return _last_crossing(response.times[:n], values, response.deflection_rate[:n],
                          tolerance, value_at, rate_at)


def peak_deflection(axis: FlexibleAxis, motion: Motion, step: Optional[float] = None) -> float:
    """Largest |e| (unit) between start_time and end_time, refined between grid samples."""
    response = simulate_motion(axis, motion, step)
    n = response.end_index + 1
    values = np.abs(response.deflection[:n])
    best = float(np.max(values))
    if n < 2:
        return best
    value_at, rate_at = _motion_evaluators(axis, response)
    rates = response.deflection_rate[:n]
    times = response.times[:n]
    i = int(np.argmax(values))
    for j in (i - 1, i):
        if 0 <= j < n - 1 and rates[j] * rates[j + 1] < 0.0:
            t_peak = brentq(rate_at, times[j], times[j + 1],
                            xtol=1e-15 * max(1.0, abs(times[j + 1])))
            best = max(best, abs(value_at(t_peak)))
    return best


# --------------------------------------------------------------------- kinematics
def _one_sided_offset(times: np.ndarray) -> np.ndarray:
    """Offset (s) to read one-sided limits at `times`: 1 ns, more where floats are coarse."""
    return np.maximum(1e-9, 16.0 * np.spacing(np.abs(times)))


def peaks(motion: Motion, n_dense: int = 20001) -> Peaks:
    """
    Peaks on a dense uniform sample plus both sides of every event, start and end.

    A jump of the velocity (acceleration) across an event makes the acceleration (jerk)
    peak inf.
    """
    start, end = float(motion.start_time), float(motion.end_time)
    dense = np.linspace(start, end, max(2, int(n_dense)))
    events = np.unique(np.concatenate([np.asarray(motion.event_times(), dtype=float)
                                       .reshape(-1), [start, end]]))
    events = events[np.isfinite(events)]
    offset = _one_sided_offset(events)
    left, right = events - offset, events + offset
    times = np.concatenate([dense, events, left, right])
    values = np.asarray(motion.evaluate(times), dtype=float)
    p, v, a, j = values[0], values[1], values[2], values[3]
    peak_v = float(np.max(np.abs(v)))
    peak_a = float(np.max(np.abs(a)))
    peak_j = float(np.max(np.abs(j)))
    m = len(dense) + len(events)
    k = len(events)
    v_l, v_r = v[m:m + k], v[m + k:]
    a_l, a_r = a[m:m + k], a[m + k:]
    j_l, j_r = j[m:m + k], j[m + k:]
    span = 2.0 * offset
    v_jump = np.abs(v_r - v_l) > 2.0 * span * np.maximum(np.abs(a_l), np.abs(a_r)) \
        + 1e-7 * peak_v
    a_jump = np.abs(a_r - a_l) > 2.0 * span * np.maximum(np.abs(j_l), np.abs(j_r)) \
        + 1e-7 * peak_a
    if np.any(v_jump):
        peak_a = math.inf
    if np.any(a_jump):
        peak_j = math.inf
    return Peaks(velocity=peak_v, acceleration=peak_a, jerk=peak_j,
                 min_position=float(np.min(p)), max_position=float(np.max(p)))


def limits_ok(motion: Motion, limits: JointLimits, rtol: float = 1e-6,
              n_dense: int = 20001) -> LimitCheck:
    """
    Check peak velocity, acceleration, jerk and the position bounds with relative slack.

    Failed names: 'velocity', 'acceleration', 'jerk', 'min_position', 'max_position'.
    """
    found = peaks(motion, n_dense)
    failed = []
    for name, peak, bound in (('velocity', found.velocity, limits.max_velocity),
                              ('acceleration', found.acceleration, limits.max_acceleration),
                              ('jerk', found.jerk, limits.max_jerk)):
        if not (math.isinf(bound) or peak <= bound * (1.0 + rtol)):
            failed.append(name)
    scale = max(abs(float(motion.goal) - float(motion.start_position)),
                abs(limits.min_position or 0.0), abs(limits.max_position or 0.0), 1e-300)
    if limits.min_position is not None and found.min_position < limits.min_position \
            - rtol * scale:
        failed.append('min_position')
    if limits.max_position is not None and found.max_position > limits.max_position \
            + rtol * scale:
        failed.append('max_position')
    return LimitCheck(ok=not failed, failed=tuple(failed), peaks=found)


# --------------------------------------------------------------------- report
def evaluate_motion(axis: FlexibleAxis, motion: Motion, tolerance: float,
                    reference_motion: Optional[Motion] = None,
                    limits: Optional[JointLimits] = None,
                    step: Optional[float] = None, n_dense: int = 20001) -> MethodReport:
    """
    Compute all figures of one motion (see `MethodReport`).

    The percentages are nan without a reference, limits_ok is None without limits.
    """
    tolerance = float(tolerance)
    if not (tolerance > 0.0 and math.isfinite(tolerance)):
        raise ValueError(f'tolerance must be finite and > 0, got {tolerance!r}')
    response = simulate_motion(axis, motion, step)
    residual = float(np.sum(axis.residual_envelope(response.end_state)))
    pct_e = pct_s = math.nan
    if reference_motion is not None:
        ref = simulate_motion(axis, reference_motion, step)
        pct_e = _percent(axis, response, ref, 'E')
        pct_s = _percent(axis, response, ref, 'S')
    if limits is None:
        found, ok = peaks(motion, n_dense), None
    else:
        check = limits_ok(motion, limits, n_dense=n_dense)
        found, ok = check.peaks, check.ok
    return MethodReport(duration_s=float(motion.end_time) - float(motion.start_time),
                        settle_time_s=_settle(axis, float(motion.start_time), response,
                                              tolerance, True),
                        residual_m=residual, residual_pct_E=pct_e, residual_pct_S=pct_s,
                        peak_velocity=found.velocity, peak_acceleration=found.acceleration,
                        peak_jerk=found.jerk, limits_ok=ok)
