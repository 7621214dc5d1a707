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
from typing import List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import gammainc

from .limits import Mode
from .reference import DEGREE, derivatives_at, PiecewiseReference


def _gamma_ratios(x: ArrayLike) -> np.ndarray:
    """
    Return P(n, x) / x^n = int_0^1 e^{-x u} u^(n-1) du / (n-1)! for n = 1..DEGREE + 1, x >= 0.

    Shape x.shape + (DEGREE + 1,). P is the regularised lower incomplete gamma function,
    evaluated for the highest order only (below x = 1e-8 the first two terms of its series,
    (1 - n x / (n + 1)) / n!, exact to double precision); the lower orders follow from
    g_n = x g_(n+1) + e^{-x} / n!, a sum of two positive terms (no cancellation).
    """
    x = np.asarray(x, dtype=float)
    top = DEGREE + 1
    small = x < 1e-8
    safe = np.where(small, 1.0, x)
    ratio = np.where(small, (1.0 - top * x / (top + 1.0)) / math.factorial(top),
                     gammainc(top, safe) / safe ** top)
    result = np.empty(x.shape + (top,))
    result[..., top - 1] = ratio
    fade = np.exp(-x)
    for order in range(top - 1, 0, -1):
        ratio = x * ratio + fade / math.factorial(order)
        result[..., order - 1] = ratio
    return result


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
        return 1.0 / (self.length * float(_gamma_ratios(self.decay * self.length)[0]))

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
                    decay: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return G(sigma) = int_0^sigma e^{-s (sigma - u)} p(u) du and p, p', ..., p^(DEGREE) there.

    G = sum_k (-1)^k p^(k)(sigma) sigma^{k+1} P(k+1, s sigma) / (s sigma)^{k+1}, exact for p of
    degree <= DEGREE with ascending `coefficients` (n, DEGREE + 1) at `local` (n,); `decay`
    the s of every row, or of each (n,).
    """
    derivative = derivatives_at(coefficients, local, DEGREE + 1)
    weights = _SIGNS * local[:, None] ** _ORDERS * _gamma_ratios(decay * local)
    return np.einsum('kn,nk->n', derivative, weights), derivative


class FilteredReference:
    """
    The output y = h * q of one smoothing filter over one reference, ready to evaluate.

    With E(t) = int_{-inf}^t e^{-s (t - u)} (q(u) - q_0) du (the state of an exponential
    filter; q_0 the reference's first position), y(t) = q_0 + c (E(t) - e^{-s T} E(t - T)).
    E is stored exactly at every break; in between it is e^{-s sigma} E_j + G_j(sigma).
    Derivatives follow from E' = (q - q_0) - s E, so every derivative is a difference of
    quantities of the size of the motion, never of the absolute position.
    `filtered_outputs` evaluates several at once, in one vectorised pass (what a planner needs
    for the joints of a goal).
    """

    def __init__(self, smoothing: SmoothingFilter, reference: PiecewiseReference) -> None:
        self.smoothing = smoothing
        self.offset = reference.first_position
        rows = np.zeros((len(reference.breaks), DEGREE + 1))
        rows[:-1] = reference.coefficients
        rows[:-1, 0] += reference.origin - self.offset
        rows[-1, 0] = reference.final_position - self.offset  # resting after the end
        self._coefficients = rows
        self._starts = reference.breaks
        self._fade = math.exp(-smoothing.decay * smoothing.length)
        # E at every break: computed on the first evaluation (for all its filters at once)
        self._states: Optional[np.ndarray] = None

    def outputs(self, times: ArrayLike, orders: int = 4) -> np.ndarray:
        """
        Return derivatives 0..orders-1 (position, velocity, ...) at `times` (s): (orders, n).

        Up to MAX_ORDERS orders (E^(n) = q^(n-1) - s E^(n-1) needs q^(n-1) <= DEGREE).
        """
        return filtered_outputs([self], [times], orders)[0]


def filtered_outputs(filters: Sequence[FilteredReference], times: Sequence[ArrayLike],
                     orders: int = 4) -> List[np.ndarray]:
    """
    Return FilteredReference.outputs of each filter at its `times`: one vectorised pass.

    Each result is (orders, len(times[k])). Every integral term, E at t and t - T for each
    filter and the states at the breaks of the filters not evaluated before, is one row of a
    single _integral_terms call over the stacked pieces of all the filters.
    """
    if not 1 <= orders <= MAX_ORDERS:
        raise ValueError(f'orders must be 1..{MAX_ORDERS}, got {orders}')
    if not filters:
        return []
    # the queries: t and t - T of each filter, on the piece that holds each (0 before it)
    times = [np.atleast_1d(np.asarray(instants, dtype=float)) for instants in times]
    queries = [np.concatenate([instants, instants - f.smoothing.length])
               for f, instants in zip(filters, times)]
    counts = [len(both) for both in queries]
    index = np.concatenate([np.searchsorted(f._starts, both, side='right') - 1
                            for f, both in zip(filters, queries)])
    before = index < 0
    row = np.maximum(index, 0) + np.repeat(np.cumsum([0] + [len(f._starts) for f in filters])
                                           [:-1], counts)  # (in the stacked pieces)
    local = np.where(before, 0.0,
                     np.concatenate(queries) - np.concatenate([f._starts for f in filters])[row])
    decay = np.repeat([f.smoothing.decay for f in filters], counts)
    # the set-up rows first: each piece of an unprepared filter over its whole width
    unprepared = [f for f in filters if f._states is None]
    widths = [np.diff(f._starts) for f in unprepared]
    setup_width = np.concatenate(widths + [np.empty(0)])
    setup = len(setup_width)
    setup_decay = np.repeat([f.smoothing.decay for f in unprepared], [len(w) for w in widths])
    integral, motion = _integral_terms(
        np.concatenate([f._coefficients[:-1] for f in unprepared]
                       + [np.concatenate([f._coefficients for f in filters])[row]]),
        np.concatenate([setup_width, local]), np.concatenate([setup_decay, decay]))
    ends = integral[:setup].tolist()
    fades = np.exp(-setup_decay * setup_width).tolist()
    first = 0
    for f, width in zip(unprepared, widths):  # E_(j+1) = e^{-s w_j} E_j + G_j(w_j)
        states = [0.0]
        for j in range(first, first + len(width)):
            states.append(fades[j] * states[-1] + ends[j])
        first += len(width)
        f._states = np.array(states)
    state = np.empty((orders, len(row)))
    state[0] = (np.exp(-decay * local) * np.concatenate([f._states for f in filters])[row]
                + integral[setup:])
    for order in range(1, orders):
        state[order] = motion[order - 1, setup:] - decay * state[order - 1]
    state[:, before] = 0.0  # (E is 0 before the reference starts)
    results, first = [], 0
    for f, count in zip(filters, counts):
        now, then = state[:, first:first + count // 2], state[:, first + count // 2:first + count]
        result = f.smoothing.height * (now - f._fade * then)
        result[0] += f.offset
        results.append(result)
        first += count
    return results
