"""
IIR trajectory filters of the paper's section 4.1, tuned to one mode.

The notch (eq. 19) and the inverse model (eq. 18):

    notch          F(s) = (s^2 + w^2) / (s^2 + (w / Q) s + w^2)
    inverse model  F(s) = (s^2 + 2 z w s + w^2) / (w^2 (1 + ta s) (1 + tb s))

w = 2 pi f and z are the mode's natural angular frequency and damping ratio. The inverse model
is eq. 18 scaled to unit static gain (the paper's form has gain w^2), so that it keeps the end
point of a move; its zeros sit on the mode's poles, its poles 1/ta, 1/tb are chosen fast.

Unlike the FIR filters (shapers, smoothing), these have an infinite tail: the filtered move's
end is not exactly predictable (notch), and the inverse model needs a reference smooth enough
for its order (its step response jumps). `apply` gives the exact response of the filter to a
motion sampled at given instants and rebuilt between samples by quintic Hermite interpolation,
with the same exact discretisation (matrix exponential) as the flexible-axis simulation.

Units: frequencies in Hz, time in s, positions in the joint's unit.
"""
from __future__ import annotations

import math
from typing import Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm
from scipy.signal import tf2ss

from .flexible_axis import hermite_step_matrices
from .limits import Mode
from .metrics import Motion


class LinearFilter:
    """Proper SISO filter F(s) = num(s) / den(s) (coefficients in descending powers of s)."""

    def __init__(self, numerator: ArrayLike, denominator: ArrayLike) -> None:
        """Store the polynomials; the static gain F(0) must be 1 and the filter stable."""
        self.numerator = np.atleast_1d(np.asarray(numerator, dtype=float))
        self.denominator = np.atleast_1d(np.asarray(denominator, dtype=float))
        if len(self.numerator) > len(self.denominator):
            raise ValueError('the filter must be proper (numerator degree <= denominator)')
        if not np.all(np.roots(self.denominator).real < 0.0):
            raise ValueError('the filter must be stable (poles in the left half plane)')
        gain = self.numerator[-1] / self.denominator[-1]
        if not math.isclose(gain, 1.0, rel_tol=1e-9):
            raise ValueError(f'the filter must have unit static gain, got {gain!r}')
        a, b, c, d = tf2ss(self.numerator, self.denominator)
        self._a, self._b = a, b.reshape(-1)
        self._c, self._d = c.reshape(-1), float(d.reshape(-1)[0])

    def state_space(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Return (A, B, C, D) of x' = A x + B q, y = C x + D q."""
        return self._a.copy(), self._b.copy(), self._c.copy(), self._d

    def transfer(self, frequency_hz: ArrayLike) -> np.ndarray:
        """Complex frequency response F(j 2 pi f)."""
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.polyval(self.numerator, s) / np.polyval(self.denominator, s)

    def step_response(self, times: ArrayLike) -> np.ndarray:
        """Response (exact) to a unit step at t = 0, at `times` (s; 0 before the step)."""
        times = np.asarray(times, dtype=float)
        n = len(self._b)
        solve = np.linalg.solve(self._a, self._b)      # A^-1 B
        values = np.zeros(times.shape)
        for index, t in np.ndenumerate(times):
            if t >= 0.0:
                values[index] = self._d + self._c @ (expm(self._a * t) - np.eye(n)) @ solve
        return values

    def apply(self, motion: Motion, times: ArrayLike) -> np.ndarray:
        """
        Position, velocity and acceleration of the filtered motion at `times`: shape (3, n).

        The filter starts at rest at the motion's start position: `times` must increase
        strictly and begin no later than the motion's start. Between samples the motion is
        rebuilt by quintic Hermite interpolation, and the filter is integrated exactly.
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        if len(times) == 0 or np.any(np.diff(times) <= 0.0):
            raise ValueError('times must be a non-empty, strictly increasing sequence')
        if times[0] > motion.start_time:
            raise ValueError(f'times must begin at or before the motion start '
                             f'{motion.start_time}, got {times[0]}')
        samples = np.asarray(motion.evaluate(times), dtype=float)[:3]
        a, b, c, d = self._a, self._b, self._c, self._d
        n = len(b)
        # State (x_f, q, q') driven by u = q'': the motion's position enters the filter exactly.
        big_a = np.zeros((n + 2, n + 2))
        big_a[:n, :n] = a
        big_a[:n, n] = b
        big_a[n, n + 1] = 1.0
        big_b = np.zeros(n + 2)
        big_b[n + 1] = 1.0
        state = np.concatenate([-np.linalg.solve(a, b) * samples[0, 0], samples[:2, 0]])
        states = np.empty((len(times), n + 2))
        states[0] = state
        cache = {}
        for i in range(1, len(times)):
            h = times[i] - times[i - 1]
            key = round(h * 1e12)
            if key not in cache:
                cache[key] = hermite_step_matrices(big_a, big_b, h)
            phi, gain = cache[key]
            data = np.array([samples[1, i - 1], samples[2, i - 1],
                             samples[0, i] - samples[0, i - 1], samples[1, i], samples[2, i]])
            state = phi @ state + gain @ data
            states[i] = state
        x, q, rate = states[:, :n].T, states[:, n], states[:, n + 1]
        inner = a @ x + np.outer(b, q)                                  # x_f'
        position = c @ x + d * q
        velocity = c @ inner + d * rate
        acceleration = c @ (a @ inner) + (c @ b) * rate + d * samples[2]
        return np.vstack([position, velocity, acceleration])


class NotchFilter(LinearFilter):
    """Notch of eq. 19 at the mode's natural frequency, quality factor `q` (dimensionless)."""

    def __init__(self, mode: Mode, q: float = 1.0) -> None:
        """Build (s^2 + w^2) / (s^2 + (w / q) s + w^2) with w the mode's omega."""
        q = float(q)
        if not (math.isfinite(q) and q > 0.0):
            raise ValueError(f'q must be finite and > 0, got {q!r}')
        self.mode, self.q = mode, q
        w = mode.omega
        super().__init__([1.0, 0.0, w * w], [1.0, w / q, w * w])


class InverseModelFilter(LinearFilter):
    """Inverse model of eq. 18 (unit static gain), with fast time constants ta, tb (s)."""

    def __init__(self, mode: Mode, ta: float, tb: float) -> None:
        """Build (s^2 + 2 z w s + w^2) / (w^2 (1 + ta s)(1 + tb s))."""
        ta, tb = float(ta), float(tb)
        for name, value in (('ta', ta), ('tb', tb)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {value!r}')
        self.mode, self.ta, self.tb = mode, ta, tb
        w, z = mode.omega, mode.damping
        super().__init__(np.array([1.0, 2.0 * z * w, w * w]) / (w * w),
                         [ta * tb, ta + tb, 1.0])
