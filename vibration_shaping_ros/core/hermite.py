"""
Hermite interpolation between two trajectory points, as a joint_trajectory_controller does it.

Between two points (t0; p0, v0, a0) and (t1; p1, v1, a1), h = t1 - t0, a ros2_control
joint_trajectory_controller runs (ros2_controllers, joint_trajectory_controller/src/
trajectory.cpp, Trajectory::interpolate_between_points):
- the quintic matching position, velocity and acceleration at both ends, when both points give
  velocities and accelerations;
- the cubic matching position and velocity, when both give velocities (but not both
  accelerations);
- the straight line through both positions otherwise.

`interpolant` returns that polynomial as ascending coefficients in the local time u = t - t0,
relative to p0 (c_0 = 0): the layout of reference.PiecewiseReference.

Error (Peano kernel). For f of class C^(d+1) on [t0, t1] (d = 3 or 5, m = (d + 1) / 2) and H
its interpolant of degree d, e = f - H = f^(d+1)(xi) (t - t0)^m (t - t1)^m / (d + 1)!, and
e^(k)(t) = h^(d+1-k) int K_k(s, u) f^(d+1) du with the Peano kernel K_k. The largest
int |K_k(s, u)| du over s equals the error for f^(d+1) = 1 (test_controller_points.py checks it
by brute force, for the derivatives the tests use), so

    |e^(k)(t)| <= PEANO[d][k] max |f^(d+1)| h^(d + 1 - k),
    PEANO[d][k] = max_{s in [0, 1]} |d^k/ds^k s^m (s - 1)^m| / (d + 1)!

and the bound is sharp: for the quintic 1/46080, sqrt(5)/30000, 1/1920 and 1/120 in position,
velocity, acceleration and jerk.

A polynomial whose data are zero but at one end, (dp, dv, da) there, is dp b_0(s) + dv h b_1(s)
+ da h^2 b_2(s) in s = (t - t0) / h (or its mirror image); END_PEAKS[d][m, k] is the peak over
[0, 1] of |d^k b_m / ds^k|, so its k-th derivative is at most sum_m |d_m| h^(m - k) END_PEAKS.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import ArrayLike

# Rows: coefficients of s^1..s^5 from (p1 - p0, v0 h, a0 h^2, v1 h, a1 h^2) (s = u / h).
_QUINTIC = np.array([[0.0, 1.0, 0.0, 0.0, 0.0],
                     [0.0, 0.0, 0.5, 0.0, 0.0],
                     [10.0, -6.0, -1.5, -4.0, 0.5],
                     [-15.0, 8.0, 1.5, 7.0, -1.0],
                     [6.0, -3.0, -0.5, -3.0, 0.5]])
_CUBIC = np.array([[0.0, 1.0, 0.0, 0.0, 0.0],
                   [3.0, -2.0, 0.0, -1.0, 0.0],
                   [-2.0, 1.0, 0.0, 1.0, 0.0],
                   [0.0, 0.0, 0.0, 0.0, 0.0],
                   [0.0, 0.0, 0.0, 0.0, 0.0]])
_LINEAR = np.array([[1.0, 0.0, 0.0, 0.0, 0.0]] + [[0.0] * 5] * 4)

_FALLING = [np.array([math.perm(n, order) for n in range(order, 6)], dtype=float)
            for order in range(6)]  # n! / (n - order)!: the order-th derivative's factors

LINEAR, CUBIC, QUINTIC = 1, 3, 5
"""Interpolation degrees: positions only; with velocities; with velocities and accelerations."""

COEFFICIENTS = {LINEAR: _LINEAR, CUBIC: _CUBIC, QUINTIC: _QUINTIC}
"""Degree -> matrix whose rows give c_1..c_5 of p0 + c1 s + ... + c5 s^5 from the end data."""


def interpolant(degree: int, delta: np.ndarray, v0: np.ndarray, a0: np.ndarray,
                v1: np.ndarray, a1: np.ndarray, h: np.ndarray) -> np.ndarray:
    """
    Return the controller's polynomial between two points: ascending coefficients (..., 6).

    `degree` is LINEAR, CUBIC or QUINTIC; `delta` = p1 - p0; the polynomial is in u = t - t0
    (s), relative to p0, over the width `h` > 0. Arguments broadcast together; the
    accelerations are ignored by the cubic, velocities and accelerations by the line.
    """
    delta, v0, a0, v1, a1, h = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                                     for x in (delta, v0, a0, v1, a1, h)))
    data = np.stack([delta, v0 * h, a0 * h * h, v1 * h, a1 * h * h], axis=-1)
    normalised = data @ COEFFICIENTS[degree].T  # coefficients of s^1..s^5
    powers = h[..., None] ** np.arange(1, 6)
    return np.concatenate([np.zeros(delta.shape + (1,)), normalised / powers], axis=-1)


def _data(positions: ArrayLike, velocities: Optional[ArrayLike],
          accelerations: Optional[ArrayLike]) -> Tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Return the degree the fields give and positions, velocities, accelerations (or 0)."""
    positions = np.asarray(positions, dtype=float)
    zeros = np.zeros_like(positions)
    degree = QUINTIC if accelerations is not None else CUBIC if velocities is not None else LINEAR
    v = zeros if velocities is None else np.asarray(velocities, dtype=float)
    a = zeros if accelerations is None else np.asarray(accelerations, dtype=float)
    return degree, positions, v, a


def polynomial_derivatives(coefficients: np.ndarray, u: np.ndarray, orders: int
                           ) -> np.ndarray:
    """
    Return derivatives 0..orders-1 of polynomials at `u`, by Horner: (orders, ...).

    `coefficients` (..., 6) are ascending, `u` broadcasts with their leading axes.
    """
    ascending = np.moveaxis(coefficients, -1, 0)
    values = []
    for order in range(orders):
        chosen = ascending[order:] * _FALLING[order].reshape((-1,) + (1,) * (ascending.ndim - 1))
        value = chosen[-1]
        for index in range(len(chosen) - 2, -1, -1):
            value = value * u + chosen[index]
        values.append(value)
    return np.stack(values)


def interpolate(times: ArrayLike, positions: ArrayLike, velocities: Optional[ArrayLike],
                accelerations: Optional[ArrayLike], at: ArrayLike, orders: int = 3
                ) -> np.ndarray:
    """
    Return the controller's interpolation of a trajectory's points at the instants `at`.

    `times` (n,) strictly increase (s); `positions` (n, joints); `velocities` and
    `accelerations` the same or None (the degree follows: quintic, cubic or line). At t in
    [times[i], times[i + 1]) the segment from point i; before the first point its state,
    after the last one the last point held (velocity and acceleration zero if not given).
    Shape (orders, len(at), joints), derivatives 0..orders-1 (orders <= 6).
    """
    times = np.asarray(times, dtype=float)
    degree, positions, v, a = _data(positions, velocities, accelerations)
    at = np.asarray(at, dtype=float)
    out = np.zeros((orders, len(at), positions.shape[1]))
    segment = np.searchsorted(times, at, side='right') - 1
    inside = (segment >= 0) & (segment < len(times) - 1)
    if len(times) > 1 and inside.any():
        # every segment's polynomial once (segments, joints, 6), then each instant's own
        c = interpolant(degree, positions[1:] - positions[:-1], v[:-1], a[:-1], v[1:], a[1:],
                        np.diff(times)[:, None])
        c[..., 0] = positions[:-1]
        k = segment[inside]
        u = (at[inside] - times[k])[:, None]
        out[:, inside] = polynomial_derivatives(c[k], u, orders)
    for mask, index in ((segment < 0, 0), (segment >= len(times) - 1, len(times) - 1)):
        out[0, mask] = positions[index]
        if orders > 1:
            out[1, mask] = v[index]
        if orders > 2:
            out[2, mask] = a[index]
    return out


def interpolate_segments(times: ArrayLike, positions: ArrayLike,
                         velocities: Optional[ArrayLike], accelerations: Optional[ArrayLike],
                         fractions: ArrayLike) -> np.ndarray:
    """
    Return the controller's interpolated positions at `fractions` of every segment.

    The fields as in `interpolate`; `fractions` (f,) in [0, 1): the instants times[i] +
    fraction (times[i + 1] - times[i]). The polynomial of `interpolate` in s = fraction,
    p_i + sum_k c_k s^k (COEFFICIENTS from the end data), for every segment in one matrix
    product (equal to `interpolate` to rounding). Shape (n - 1, f, joints).
    """
    times = np.asarray(times, dtype=float)
    degree, positions, v, a = _data(positions, velocities, accelerations)
    fractions = np.asarray(fractions, dtype=float)
    h = np.diff(times)[:, None]
    data = np.stack([positions[1:] - positions[:-1], v[:-1] * h, a[:-1] * (h * h), v[1:] * h,
                     a[1:] * (h * h)], axis=1)  # (n - 1, 5, joints)
    basis = (fractions[:, None] ** np.arange(1, 6)) @ COEFFICIENTS[degree]  # (f, 5)
    return positions[:-1, None, :] + basis @ data


def _peak_on_unit(polynomial: Polynomial) -> float:
    """Return max |polynomial(s)| over s in [0, 1] (ends and real critical points)."""
    candidates = [0.0, 1.0]
    slope = polynomial.deriv()
    if slope.coef.any():
        candidates += [root.real for root in slope.roots()
                       if abs(root.imag) < 1e-12 and 0.0 < root.real < 1.0]
    return float(np.max(np.abs(polynomial(np.array(candidates)))))


def _peano(degree: int) -> np.ndarray:
    """Return max |d^k/ds^k s^m (s - 1)^m| / (2m)!, m = (degree + 1) / 2, for k = 0..3."""
    m = (degree + 1) // 2
    w = Polynomial([0.0, 1.0]) ** m * Polynomial([-1.0, 1.0]) ** m
    return np.array([_peak_on_unit(w.deriv(k)) / math.factorial(2 * m) for k in range(4)])


def _end_peaks(degree: int) -> np.ndarray:
    """[m, k]: peak |k-th derivative| over [0, 1] of the basis of datum m at one end."""
    matrix = COEFFICIENTS[degree]
    # the data p0 = 1 (so p1 - p0 = -1), v0 h = 1, a0 h^2 = 1, all others zero
    bases = [Polynomial(np.concatenate([[1.0], -matrix[:, 0]])),
             Polynomial(np.concatenate([[0.0], matrix[:, 1]])),
             Polynomial(np.concatenate([[0.0], matrix[:, 2]]))]
    return np.array([[_peak_on_unit(basis.deriv(k)) for k in range(4)] for basis in bases])


PEANO = {degree: _peano(degree) for degree in (CUBIC, QUINTIC)}
"""Error constants of the cubic and the quintic for position, velocity, acceleration, jerk."""

END_PEAKS = {degree: _end_peaks(degree) for degree in (CUBIC, QUINTIC)}
"""END_PEAKS[degree][m, k]: peak |k-th derivative| of the basis of datum m (p, v h, a h^2)."""
