"""
Smoothing filters, applied exactly to a piecewise-polynomial reference.

The box of the jerk-limited profile and the truncated exponential of the damped-jerk profile
(Béarée 2014).

Kernel h(t) = c e^{-s t} on [0, T], zero elsewhere, unit area: c = s / (1 - e^{-s T}); s = 0 is
the box (moving average) of length T. Its transfer function has zeros at
s' = -s +- j 2 pi k / T, so with s = z w and T = m Td they sit on the damped poles of the mode.

The filtered position y = h * q is computed in closed form piece by piece with the functions
phi_n(-x) = P(n, x) / x^n (P: regularised lower incomplete gamma), stable for every s >= 0.
Its derivatives follow from y' = c (q(t) - e^{-s T} q(t - T)) - s y (and so on), so velocity,
acceleration and jerk of the output need only the reference itself.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import gammainc

from .limits import Mode
from .reference import _DERIVATIVE, DEGREE, derivatives_at, PiecewiseReference

_FACTORIALS = np.array([math.factorial(n) for n in range(DEGREE + 3)], dtype=float)


def _phi(order: ArrayLike, x: ArrayLike) -> np.ndarray:
    """phi_order(-x) = sum_m (-x)^m / (m + order)! for x >= 0 (exponential-integrator phi)."""
    order, x = np.asarray(order), np.asarray(x, dtype=float)
    small = x < 1e-8
    safe = np.where(small, 1.0, x)
    value = gammainc(order, safe) / safe ** order
    series = 1.0 / _FACTORIALS[order] - x / _FACTORIALS[order + 1]
    return np.where(small, series, value)


_ORDERS = np.arange(1, DEGREE + 2)
_SIGNS = (-1.0) ** np.arange(DEGREE + 1)


@dataclass(frozen=True)
class SmoothingFilter:
    """Unit-area kernel c e^{-decay t} on [0, length] (s, 1/s); decay 0 is the box filter."""

    length: float
    decay: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.length) and self.length > 0.0):
            raise ValueError(f'smoothing length must be finite and > 0, got {self.length!r}')
        if not (math.isfinite(self.decay) and self.decay >= 0.0):
            raise ValueError(f'smoothing decay must be finite and >= 0, got {self.decay!r}')

    @classmethod
    def for_mode(cls, mode: Mode, periods: int = 1, damped: bool = True) -> 'SmoothingFilter':
        """Tuned to `mode`: length `periods` x the damped period; decay z w if `damped`."""
        return cls(periods * mode.damped_period, mode.decay_rate if damped else 0.0)

    @property
    def height(self) -> float:
        """Kernel value at t = 0: c = s / (1 - e^{-s T}) (1/s)."""
        return 1.0 / (self.length * float(_phi(1, np.array(self.decay * self.length))))

    @property
    def jerk_factor(self) -> float:
        """
        Return the jerk factor k = c T = s T / (1 - e^{-s T}).

        It is the peak jerk over the box's Amax / T (THEORY.md 3).
        """
        return self.height * self.length

    def transfer(self, frequency_hz: ArrayLike) -> np.ndarray:
        """Complex frequency response F(j 2 pi f)."""
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float) + self.decay
        return self.height * self.length * np.where(
            np.abs(s) * self.length < 1e-8, 1.0 - s * self.length / 2,
            -np.expm1(-s * self.length) / np.where(s == 0, 1.0, s * self.length))

    def convolve(self, reference: PiecewiseReference, times: ArrayLike) -> np.ndarray:
        """Return the filtered position (h * q)(t) at `times`, exact."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        length, decay = self.length, self.decay
        # Pieces, with constant extensions of one kernel length on both sides.
        starts = np.concatenate([[reference.breaks[0] - length], reference.breaks[:-1],
                                 [reference.breaks[-1]]])
        widths = np.concatenate([[length], np.diff(reference.breaks), [length]])
        coefficients = np.vstack([np.eye(1, DEGREE + 1) * (reference.first_position
                                                           - reference.origin),
                                  reference.coefficients,
                                  np.eye(1, DEGREE + 1) * (reference.final_position
                                                           - reference.origin)])
        clamped = np.clip(times, reference.breaks[0], reference.breaks[-1] + length)
        since = clamped[:, None] - starts[None, :]                 # t - b_j
        upper = np.minimum(widths[None, :], since)                 # sigma_1
        window = upper - np.maximum(0.0, since - length)           # W
        active = window > 0.0
        window = np.where(active, window, 0.0)
        upper = np.where(active, upper, 0.0)
        # sum_k (-1)^k p^(k)(sigma_1) W^{k+1} phi_{k+1}(-s W), all pieces and orders at once
        derivative = derivatives_at(np.broadcast_to(coefficients, upper.shape + (DEGREE + 1,)),
                                    upper, DEGREE + 1)
        weights = (_SIGNS * window[..., None] ** _ORDERS
                   * _phi(_ORDERS, decay * window[..., None]))
        total = np.einsum('k...,...k->...', derivative, weights)
        lag = np.where(active, since - upper, 0.0)                 # tau_min >= 0
        total = np.where(active, total * np.exp(-decay * lag), 0.0)
        return reference.origin + self.height * np.sum(total, axis=1)

    def outputs(self, reference: PiecewiseReference, times: ArrayLike) -> np.ndarray:
        """Position, velocity, acceleration and jerk of h * q at `times`: shape (4, n)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        c, s = self.height, self.decay
        fade = math.exp(-s * self.length)
        result = np.empty((4, len(times)))
        result[0] = self.convolve(reference, times)
        # Velocity and acceleration convolve the reference's own derivatives: deriving them from
        # the position (y' = c (q - e^{-sT} q(t - T)) - s y) cancels terms of the size of the
        # position and loses all accuracy far from the origin.
        for order in (1, 2):
            result[order] = self.convolve(_derivative(reference, order, self.length), times)
        now = reference.evaluate(times, 2)
        then = reference.evaluate(times - self.length, 2)
        result[3] = c * (now - fade * then) - s * result[2]
        return result


def _derivative(reference: PiecewiseReference, order: int,
                margin: float) -> PiecewiseReference:
    """
    Return the `order`-th derivative of `reference` as a reference.

    It is zero (at rest) for `margin` before and after `reference`.
    """
    zero = np.zeros((1, DEGREE + 1))
    breaks = np.concatenate([[reference.breaks[0] - margin], reference.breaks,
                             [reference.breaks[-1] + margin]])
    coefficients = np.vstack([zero, reference.coefficients @ _DERIVATIVE[order], zero])
    return PiecewiseReference(breaks, coefficients, 0.0)
