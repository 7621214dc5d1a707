"""
Smoothing filters, applied exactly to a piecewise-polynomial reference.

The box of the jerk-limited profile and the truncated exponential of the damped-jerk profile
(Béarée 2014).

Kernel h(t) = c e^{-s t} on [0, T], zero elsewhere, unit area: c = s / (1 - e^{-s T}); s = 0 is
the box (moving average) of length T. Its transfer function has zeros at
s' = -s +- j 2 pi k / T, so with s = z w and T = m Td they sit on the damped poles of the mode.

The filtered motion y = h * q is evaluated in closed form (FilteredReference): the state of the
exponential filter is kept exactly at every break of the reference, and inside a piece it is a
sum of polynomial terms weighted by P(n, x) / x^n (P: regularised lower incomplete
gamma), stable for every s >= 0. Velocity, acceleration and jerk follow from the same state.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
import math
from typing import Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import gamma, gammainc

from .limits import Mode
from .reference import DEGREE, derivatives_at, PiecewiseReference


def _gamma_ratio(order: ArrayLike, x: ArrayLike) -> np.ndarray:
    """
    Return P(n, x) / x^n = int_0^1 e^{-x u} u^(n-1) du / (n-1)! for x >= 0 (n = `order`).

    P is the regularised lower incomplete gamma function; below x = 1e-8 the first two terms
    of the series, (1 - n x / (n + 1)) / n!, are exact to double precision.
    """
    order, x = np.asarray(order, dtype=float), np.asarray(x, dtype=float)
    small = x < 1e-8
    if not small.any():
        return gammainc(order, x) / x ** order
    safe = np.where(small, 1.0, x)
    value = gammainc(order, safe) / safe ** order
    series = (1.0 - order * x / (order + 1.0)) / gamma(order + 1.0)
    return np.where(small, series, value)


_ORDERS = np.arange(1.0, DEGREE + 2.0)
MAX_ORDERS = DEGREE + 2
"""Derivatives 0..DEGREE + 1 of a filtered reference are available (FilteredReference)."""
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
    @lru_cache(maxsize=1024)
    def for_mode(cls, mode: Mode, periods: int = 1, damped: bool = True) -> 'SmoothingFilter':
        """
        Tuned to `mode`: length `periods` x the damped period; decay z w if `damped`.

        Cached (the filters are immutable): the jerk tuning tries the same few for every goal.
        """
        return cls(periods * mode.damped_period, mode.decay_rate if damped else 0.0)

    @cached_property
    def height(self) -> float:
        """Kernel value at t = 0: c = s / (1 - e^{-s T}) (1/s)."""
        return 1.0 / (self.length * float(_gamma_ratio(1, np.array(self.decay * self.length))))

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
        return self.jerk_factor * np.where(
            np.abs(s) * self.length < 1e-8, 1.0 - s * self.length / 2,
            -np.expm1(-s * self.length) / np.where(s == 0, 1.0, s * self.length))


def _integral_terms(coefficients: np.ndarray, local: np.ndarray,
                    decay: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return G(sigma) = int_0^sigma e^{-s (sigma - u)} p(u) du and p, p', ..., p^(DEGREE) there.

    G = sum_k (-1)^k p^(k)(sigma) sigma^{k+1} P(k+1, s sigma) / (s sigma)^{k+1}, exact for p of
    degree <= DEGREE with ascending `coefficients` (n, DEGREE + 1) at `local` (n,).
    """
    derivative = derivatives_at(coefficients, local, DEGREE + 1)
    weights = _SIGNS * local[:, None] ** _ORDERS * _gamma_ratio(_ORDERS, decay * local[:, None])
    return np.einsum('kn,nk->n', derivative, weights), derivative


class FilteredReference:
    """
    The output y = h * q of one smoothing filter over one reference, ready to evaluate.

    With E(t) = int_{-inf}^t e^{-s (t - u)} (q(u) - q_0) du (the state of an exponential
    filter; q_0 the reference's first position), y(t) = q_0 + c (E(t) - e^{-s T} E(t - T)).
    E is stored exactly at every break; in between it is e^{-s sigma} E_j + G_j(sigma).
    Derivatives follow from E' = (q - q_0) - s E, so every derivative is a difference of
    quantities of the size of the motion, never of the absolute position.
    """

    def __init__(self, smoothing: SmoothingFilter, reference: PiecewiseReference) -> None:
        self.smoothing = smoothing
        self.offset = reference.first_position
        pieces = reference.coefficients.copy()
        pieces[:, 0] += reference.origin - self.offset
        rest = np.eye(1, DEGREE + 1) * (reference.final_position - self.offset)
        self._coefficients = np.vstack([pieces, rest])     # last: resting after the end
        self._starts = reference.breaks
        widths = np.diff(reference.breaks)
        decay = smoothing.decay
        ends, _ = _integral_terms(pieces, widths, decay)
        fades = np.exp(-decay * widths)
        states = np.zeros(len(self._starts))
        for j in range(len(widths)):
            states[j + 1] = fades[j] * states[j] + ends[j]
        self._states = states
        self._fade = math.exp(-decay * smoothing.length)

    def _state(self, times: np.ndarray, orders: int) -> np.ndarray:
        """Return E and its derivatives up to `orders` - 1 at `times` (s); 0 before start."""
        index = np.searchsorted(self._starts, times, side='right') - 1
        before = index < 0
        index = np.maximum(index, 0)
        local = np.where(before, 0.0, times - self._starts[index])
        decay = self.smoothing.decay
        integral, motion = _integral_terms(self._coefficients[index], local, decay)
        result = np.empty((orders, len(times)))
        result[0] = np.exp(-decay * local) * self._states[index] + integral
        for order in range(1, orders):
            result[order] = motion[order - 1] - decay * result[order - 1]
        return np.where(before, 0.0, result)

    def outputs(self, times: ArrayLike, orders: int = 4) -> np.ndarray:
        """
        Return derivatives 0..orders-1 (position, velocity, ...) at `times` (s): (orders, n).

        Up to MAX_ORDERS orders (E^(n) = q^(n-1) - s E^(n-1) needs q^(n-1) <= DEGREE).
        """
        if not 1 <= orders <= MAX_ORDERS:
            raise ValueError(f'orders must be 1..{MAX_ORDERS}, got {orders}')
        times = np.atleast_1d(np.asarray(times, dtype=float))
        length = self.smoothing.length
        both = self._state(np.concatenate([times, times - length]), orders)
        now, then = both[:, :len(times)], both[:, len(times):]
        result = self.smoothing.height * (now - self._fade * then)
        result[0] += self.offset
        return result
