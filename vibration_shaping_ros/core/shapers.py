"""
Input shapers: impulse sequences (amplitudes, times) that cancel vibration modes.

A shaper is applied by convolution with a reference motion, q*(t) = sum A_i q(t - t_i). Times
are in s, frequencies in Hz, damping is a ratio 0 <= z < 1. Amplitudes always sum to 1, times are
sorted and start at 0.

Residual vibration V (THEORY.md section 4) is returned as a fraction (0.05 = 5 %): the envelope
of the oscillation left by the shaped impulse at its own end t_n, relative to the envelope a unit
impulse leaves at its own end, for a mode of natural frequency f and damping z:

    V = e^{-z w t_n} | sum A_i e^{z w t_i} e^{j wd t_i} |,  w = 2 pi f, wd = w sqrt(1 - z^2)

ZV, MZV, ZVD and ZVDD use the closed forms of the THEORY.md table. The extra-insensitive (EI)
family starts from the published undamped closed forms (Singhose, Seering, Singer 1996;
Singhose 2009 review) and, for z > 0, solves the same EI conditions numerically.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Callable, Dict, List, Sequence, Tuple, Union

import numpy as np
from scipy import optimize

from vibration_shaping_ros.core.limits import Mode

ArrayOrFloat = Union[np.ndarray, float]

MERGE_TOLERANCE_S = 1e-12
"""Impulses closer than this (s) are merged by `Shaper.convolve`."""

SUM_TOLERANCE = 1e-9
"""Allowed deviation of the amplitude sum from 1."""

_BAND_TOLERANCE = 1e-9    # V may exceed vtol by this much and still count as inside the band
_BAND_SCAN_LIMIT = 1000.0  # insensitivity() scans up to this multiple of the design frequency
_BAND_CHUNK = 4096        # grid points evaluated per step of the outward scan


def _as_vector(name: str, values: object) -> np.ndarray:
    """Return a finite 1-D float copy of `values` or raise ValueError."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be numbers, got {values!r}') from None
    array = np.atleast_1d(array)
    if array.ndim != 1:
        raise ValueError(f'{name} must be one-dimensional, got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {values!r}')
    return array


def _check_damping(damping: float) -> float:
    try:
        z = float(damping)
    except (TypeError, ValueError):
        raise ValueError(f'damping must be a number, got {damping!r}') from None
    if not 0.0 <= z < 1.0:
        raise ValueError(f'damping must satisfy 0 <= damping < 1, got {damping!r}')
    return z


def _check_vtol(vtol: float) -> float:
    try:
        value = float(vtol)
    except (TypeError, ValueError):
        raise ValueError(f'vtol must be a number, got {vtol!r}') from None
    if not 0.0 < value < 1.0:
        raise ValueError(f'vtol must satisfy 0 < vtol < 1 (a fraction), got {vtol!r}')
    return value


@dataclass(frozen=True, eq=False)
class Shaper:
    """
    Impulse sequence: `amplitudes` (sum 1) at `times` (s, sorted, first 0).

    The arrays are read-only copies. Use `custom()` to build one from unsorted or unnormalised
    data.
    """

    amplitudes: np.ndarray
    times: np.ndarray

    def __post_init__(self) -> None:
        """Validate and store read-only copies; raise ValueError on bad data."""
        amplitudes = _as_vector('shaper amplitudes', self.amplitudes)
        times = _as_vector('shaper times', self.times)
        if amplitudes.size == 0 or amplitudes.size != times.size:
            raise ValueError(f'shaper needs as many amplitudes as times (>= 1), got '
                             f'{amplitudes.size} and {times.size}')
        if np.any(np.diff(times) < 0.0):
            raise ValueError(f'shaper times must be sorted non-decreasing, got {times}')
        if times[0] != 0.0:
            raise ValueError(f'first shaper time must be 0, got {times[0]}')
        total = float(np.sum(amplitudes))
        if abs(total - 1.0) > SUM_TOLERANCE:
            raise ValueError(f'shaper amplitudes must sum to 1, got {total!r}')
        amplitudes.setflags(write=False)
        times.setflags(write=False)
        object.__setattr__(self, 'amplitudes', amplitudes)
        object.__setattr__(self, 'times', times)

    def __reduce__(self) -> Tuple[type, Tuple[List[float], List[float]]]:
        """Pickle as plain lists: half the time of arrays (shapers cross processes)."""
        return Shaper, (self.amplitudes.tolist(), self.times.tolist())

    def __eq__(self, other: object) -> bool:
        """Compare impulse by impulse (exact)."""
        if not isinstance(other, Shaper):
            return NotImplemented
        return (np.array_equal(self.amplitudes, other.amplitudes)
                and np.array_equal(self.times, other.times))

    def __hash__(self) -> int:
        """Return a hash of the impulse data."""
        return hash((self.amplitudes.tobytes(), self.times.tobytes()))

    def __len__(self) -> int:
        """Return the number of impulses."""
        return int(self.times.size)

    @property
    def duration(self) -> float:
        """Time of the last impulse (s): how much the shaper lengthens a move."""
        return float(self.times[-1])

    @property
    def is_positive(self) -> bool:
        """Return True if no amplitude is negative (then shaping never raises |v|, |a|, |j|)."""
        return bool(np.all(self.amplitudes >= 0.0))

    def convolve(self, other: 'Shaper') -> 'Shaper':
        """
        Return the cascade of both shapers: times add, amplitudes multiply.

        Impulses closer than MERGE_TOLERANCE_S are merged (amplitudes added).
        """
        times = np.add.outer(self.times, other.times).ravel()
        amplitudes = np.multiply.outer(self.amplitudes, other.amplitudes).ravel()
        order = np.argsort(times, kind='stable')
        times, amplitudes = times[order], amplitudes[order]
        starts = np.concatenate(([True], np.diff(times) > MERGE_TOLERANCE_S))
        groups = np.cumsum(starts) - 1
        merged = np.zeros(int(groups[-1]) + 1)
        np.add.at(merged, groups, amplitudes)
        return Shaper(merged / merged.sum(), times[starts])

    def residual_vibration(self, frequency_hz: ArrayOrFloat, damping: float) -> ArrayOrFloat:
        """
        Return the residual vibration V (fraction, 1 = unshaped) for modes (frequency_hz, damping).

        Vectorised over `frequency_hz` (Hz, >= 0); returns a float for a scalar frequency. Uses
        the damped frequency of the evaluated mode and the factor e^{-z w t_n}.
        """
        z = _check_damping(damping)
        frequency = np.asarray(frequency_hz, dtype=float)
        if not np.all(np.isfinite(frequency)) or np.any(frequency < 0.0):
            raise ValueError(f'frequency_hz must be finite and >= 0, got {frequency_hz!r}')
        omega = 2.0 * math.pi * frequency[..., np.newaxis]
        # e^{-z w (t_n - t_i)} e^{j wd t_i}: written so that nothing overflows.
        rates = -z * (self.times[-1] - self.times) + 1j * math.sqrt(1.0 - z * z) * self.times
        value = np.abs(np.exp(omega * rates) @ self.amplitudes)
        return float(value) if value.ndim == 0 else value

    def insensitivity(self, vtol: float, design_frequency_hz: float, damping: float) -> float:
        """
        Return the width of the contiguous band where V <= vtol, over the design frequency.

        The band is the one around the design frequency. Its edges are bracketed by an outward
        scan on a fine frequency grid and refined by Brent's method. Returns 0 if V > vtol at
        the design frequency, and math.inf if V stays <= vtol at all higher frequencies
        (possible for damping > 0 when the last impulse is smaller than vtol) or up to the scan
        limit of 1000 times the design frequency.
        """
        vtol = float(vtol)
        if not math.isfinite(vtol) or vtol <= 0.0:
            raise ValueError(f'vtol must be finite and > 0, got {vtol!r}')
        design = float(design_frequency_hz)
        if not math.isfinite(design) or design <= 0.0:
            raise ValueError(f'design_frequency_hz must be finite and > 0, got '
                             f'{design_frequency_hz!r}')
        z = _check_damping(damping)

        def excess(frequency: ArrayOrFloat) -> ArrayOrFloat:
            return self.residual_vibration(frequency, z) - vtol

        if excess(design) > _BAND_TOLERANCE:
            return 0.0
        # V changes on a frequency scale of about 1 / duration: keep many points per period.
        step = design * 1e-3
        if self.duration > 0.0:
            step = min(step, 1.0 / (200.0 * self.duration))
        stop = self._upper_scan_stop(vtol + _BAND_TOLERANCE, design, z)
        upper = self._band_edge(excess, design, step, stop)
        lower = self._band_edge(excess, design, -step, 0.0)
        return (upper - lower) / design

    def _upper_scan_stop(self, limit: float, design: float, z: float) -> float:
        """Frequency above which V <= limit is certain, else the scan limit (Hz)."""
        scan_limit = design * _BAND_SCAN_LIMIT
        magnitudes = np.abs(self.amplitudes)
        gaps = self.times[-1] - self.times
        if z == 0.0 or float(np.sum(magnitudes[gaps == 0.0])) >= limit:
            return scan_limit
        # |V| <= sum |A_i| e^{-z w (t_n - t_i)}, which decreases towards the last amplitude.
        frequency = design
        while frequency < scan_limit:
            bound = magnitudes @ np.exp(-z * 2.0 * math.pi * frequency * gaps)
            if bound <= limit:
                return frequency
            frequency *= 2.0
        return scan_limit

    @staticmethod
    def _band_edge(excess: Callable[[ArrayOrFloat], ArrayOrFloat], start: float, step: float,
                   stop: float) -> float:
        """
        Return the first frequency where excess() = V - vtol rises above 0, from `start` to `stop`.

        Grid points with excess() <= _BAND_TOLERANCE count as inside (humps designed to touch
        vtol). Returns `stop` if there is no crossing going down, math.inf going up.
        """
        previous, chunk = start, _BAND_CHUNK
        while (stop - previous) * step > 0.0:
            grid = previous + step * np.arange(1, chunk + 1)
            grid = np.append(grid[(stop - grid) * step > 0.0], stop)
            outside = np.nonzero(excess(grid) > _BAND_TOLERANCE)[0]
            if outside.size:
                index = int(outside[0])
                inside = float(grid[index - 1]) if index > 0 else previous
                shift = 0.0 if excess(inside) <= 0.0 else _BAND_TOLERANCE
                return float(optimize.brentq(lambda f: excess(f) - shift, inside, grid[index],
                                             xtol=1e-14, rtol=4 * np.finfo(float).eps,
                                             maxiter=200))
            previous, chunk = float(grid[-1]), min(2 * chunk, 16 * _BAND_CHUNK)
        return math.inf if step > 0.0 else float(stop)


def identity() -> Shaper:
    """One unit impulse at 0: no shaping."""
    return Shaper(np.ones(1), np.zeros(1))


def custom(amplitudes: Sequence[float], times: Sequence[float]) -> Shaper:
    """Build a shaper from arbitrary data: sorted by time, shifted to start at 0, sum set to 1."""
    amplitudes = _as_vector('shaper amplitudes', amplitudes)
    times = _as_vector('shaper times', times)
    if amplitudes.size == 0 or amplitudes.size != times.size:
        raise ValueError(f'shaper needs as many amplitudes as times (>= 1), got '
                         f'{amplitudes.size} and {times.size}')
    total = float(np.sum(amplitudes))
    if abs(total) < 1e-12 * max(1.0, float(np.max(np.abs(amplitudes)))):
        raise ValueError(f'shaper amplitudes must not sum to zero, got {amplitudes}')
    order = np.argsort(times, kind='stable')
    return Shaper(amplitudes[order] / total, times[order] - times[order][0])


# --- closed forms (THEORY.md table) -------------------------------------------------------------
# Undamped amplitudes and impulse times as fractions of the damped period Td. For a damped mode
# each amplitude is weighted by e^{-z w t_i}, which gives the table's K^k (ZV, ZVD, ZVDD) and
# K'^k (MZV) factors exactly: V depends on the products A_i e^{z w t_i} only.
_SQRT2 = math.sqrt(2.0)
_CLOSED_FORMS: Dict[str, Tuple[Tuple[float, ...], Tuple[float, ...]]] = {
    'zv': ((1.0, 1.0), (0.0, 0.5)),
    'mzv': ((1.0 - 1.0 / _SQRT2, _SQRT2 - 1.0, 1.0 - 1.0 / _SQRT2), (0.0, 0.375, 0.75)),
    'zvd': ((1.0, 2.0, 1.0), (0.0, 0.5, 1.0)),
    'zvdd': ((1.0, 3.0, 3.0, 1.0), (0.0, 0.5, 1.0, 1.5)),
}


def _closed_form(name: str, mode: Mode) -> Shaper:
    base, fractions = _CLOSED_FORMS[name]
    times = np.asarray(fractions) * mode.damped_period
    return custom(np.asarray(base) * np.exp(-mode.decay_rate * times), times)


def zv(mode: Mode) -> Shaper:
    """Zero-vibration shaper: 2 impulses, length Td / 2."""
    return _closed_form('zv', mode)


def mzv(mode: Mode) -> Shaper:
    """Build the modified ZV shaper: 3 impulses at 0, 3/8, 3/4 Td (length 0.75 Td)."""
    return _closed_form('mzv', mode)


def zvd(mode: Mode) -> Shaper:
    """Zero-vibration-derivative shaper: 3 impulses, length Td."""
    return _closed_form('zvd', mode)


def zvdd(mode: Mode) -> Shaper:
    """ZVDD shaper (second derivative also zero): 4 impulses, length 1.5 Td."""
    return _closed_form('zvdd', mode)


# --- extra-insensitive family -------------------------------------------------------------------
# Undamped closed forms (impulses at k T / 2), Singhose, Seering, Singer 1996 / Singhose 2009.
def _ei_undamped(vtol: float) -> Tuple[float, ...]:
    return ((1.0 + vtol) / 4.0, (1.0 - vtol) / 2.0, (1.0 + vtol) / 4.0)


def _two_hump_undamped(vtol: float) -> Tuple[float, ...]:
    x = (vtol ** 2 * (math.sqrt(1.0 - vtol ** 2) + 1.0)) ** (1.0 / 3.0)
    a1 = (3.0 * x ** 2 + 2.0 * x + 3.0 * vtol ** 2) / (16.0 * x)
    return (a1, 0.5 - a1, 0.5 - a1, a1)


def _three_hump_undamped(vtol: float) -> Tuple[float, ...]:
    a1 = (1.0 + 3.0 * vtol + 2.0 * math.sqrt(2.0 * vtol * (vtol + 1.0))) / 16.0
    a2 = (1.0 - vtol) / 4.0
    return (a1, a2, 1.0 - 2.0 * (a1 + a2), a2, a1)


_EI_UNDAMPED: Dict[str, Callable[[float], Tuple[float, ...]]] = {
    'ei': _ei_undamped,
    '2hump_ei': _two_hump_undamped,
    '3hump_ei': _three_hump_undamped,
}

_DAMPING_STEP = 0.01  # continuation step in z for the damped EI solve


def _phasor(amplitudes: np.ndarray, taus: np.ndarray, z: float,
            ratio: float) -> Tuple[complex, complex]:
    """
    Return the normalised residual phasor P (|P| = V) and dP/d ratio.

    Both are evaluated at frequency ratio w / w_design.

    Times `taus` are in units of 1 / w_design (rad).
    """
    rates = -z * (taus[-1] - taus) + 1j * math.sqrt(1.0 - z * z) * taus
    terms = amplitudes * np.exp(ratio * rates)
    return complex(np.sum(terms)), complex(np.sum(terms * rates))


def _features(count: int) -> List[str]:
    """
    Return the ordered extrema of V over frequency: zero, hump, zero, ... (2 n - 3 for n impulses).

    The middle one sits at the design frequency: a hump (V = vtol) for EI and 3-hump EI, a zero
    for 2-hump EI, as in the undamped designs.
    """
    return ['zero' if k % 2 == 0 else 'hump' for k in range(2 * count - 3)]


class _EIProblem:
    """EI conditions for n impulses at damping z: unknowns amplitudes, times, extrema."""

    def __init__(self, count: int, z: float, vtol: float) -> None:
        self.count, self.z, self.vtol = count, z, vtol
        self.kinds = _features(count)
        self.middle = len(self.kinds) // 2

    def unpack(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.count
        amplitudes = x[:n]
        taus = np.concatenate(([0.0], x[n:2 * n - 1]))
        ratios = np.insert(x[2 * n - 1:], self.middle, 1.0)
        return amplitudes, taus, ratios

    def pack(self, amplitudes: np.ndarray, taus: np.ndarray, ratios: np.ndarray) -> np.ndarray:
        return np.concatenate((amplitudes, taus[1:], np.delete(ratios, self.middle)))

    def residuals(self, x: np.ndarray) -> np.ndarray:
        amplitudes, taus, ratios = self.unpack(x)
        equations = [float(np.sum(amplitudes)) - 1.0]
        for kind, ratio in zip(self.kinds, ratios):
            value, slope = _phasor(amplitudes, taus, self.z, ratio)
            if kind == 'zero':
                equations += [value.real, value.imag]
            else:
                magnitude = max(abs(value), 1e-300)
                equations += [magnitude - self.vtol,
                              (value.conjugate() * slope).real / magnitude]
        return np.asarray(equations)

    def solve(self, x0: np.ndarray) -> np.ndarray:
        solution = optimize.root(self.residuals, x0, method='hybr', options={'xtol': 1e-14})
        x = solution.x
        if np.max(np.abs(self.residuals(x))) > 1e-11:
            fitted = optimize.least_squares(self.residuals, x0, method='lm', xtol=1e-15,
                                            ftol=1e-15, gtol=1e-15)
            x = fitted.x
        return x

    def validate(self, x: np.ndarray, name: str) -> None:
        """Raise RuntimeError unless x is a positive EI design with the expected V curve."""
        amplitudes, taus, ratios = self.unpack(x)
        error = float(np.max(np.abs(self.residuals(x))))
        problems = []
        if not np.all(np.isfinite(x)) or error > 1e-9:
            problems.append(f'conditions not met (max error {error:.3g})')
        if np.any(amplitudes <= 0.0) or np.any(np.diff(taus) <= 0.0):
            problems.append('amplitudes not positive or times not increasing')
        if np.any(np.diff(ratios) <= 0.0) or ratios[0] <= 0.0:
            problems.append('suppression frequencies out of order')
        if not problems:
            grid = np.linspace(ratios[0], ratios[-1], 20001)
            rates = -self.z * (taus[-1] - taus) + 1j * math.sqrt(1.0 - self.z ** 2) * taus
            peak = float(np.max(np.abs(np.exp(np.multiply.outer(grid, rates)) @ amplitudes)))
            if peak > self.vtol + 1e-9:
                problems.append(f'V reaches {peak:.6g} > vtol inside the band')
        if problems:
            raise RuntimeError(f'{name} design failed for damping {self.z}, vtol {self.vtol}: '
                               + '; '.join(problems))


def _extrema_near_design(amplitudes: np.ndarray, taus: np.ndarray, z: float,
                         kinds: List[str]) -> np.ndarray:
    """Frequency ratios of the extrema of V (minima 'zero', maxima 'hump') around ratio 1."""
    grid = np.linspace(0.02, 3.0, 29801)
    rates = -z * (taus[-1] - taus) + 1j * math.sqrt(1.0 - z * z) * taus
    values = np.abs(np.exp(np.multiply.outer(grid, rates)) @ amplitudes)
    inner = np.arange(1, grid.size - 1)
    minima = inner[(values[inner] <= values[inner - 1]) & (values[inner] < values[inner + 1])]
    maxima = inner[(values[inner] >= values[inner - 1]) & (values[inner] > values[inner + 1])]
    found = sorted([(grid[i], 'zero') for i in minima] + [(grid[i], 'hump') for i in maxima])
    middle = len(kinds) // 2
    candidates = [k for k, (_, kind) in enumerate(found) if kind == kinds[middle]]
    if not candidates:
        raise RuntimeError('no extremum of V near the design frequency')
    centre = min(candidates, key=lambda k: abs(found[k][0] - 1.0))
    chosen = found[centre - middle:centre + middle + 1]
    if centre < middle or [kind for _, kind in chosen] != kinds:
        raise RuntimeError('residual vibration curve does not have the EI structure')
    return np.array([ratio for ratio, _ in chosen])


@functools.lru_cache(maxsize=256)
def _ei_design_or_error(name: str, z: float, vtol: float) -> Tuple[object, str]:
    """Return (`_ei_design` result, '') or (None, reason): failures are cached too."""
    try:
        return _ei_design(name, z, vtol), ''
    except RuntimeError as error:
        return None, str(error)


def _ei_design(name: str, z: float, vtol: float) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """
    Return the amplitudes and times of an EI shaper.

    Times are in units of 1 / w, w the design angular frequency.

    Starts from the undamped closed form (exact at z = 0) and follows the solution of the EI
    conditions in steps of damping up to z (continuation), validating the result.
    """
    base = np.asarray(_EI_UNDAMPED[name](vtol))
    count = base.size
    taus = math.pi * np.arange(count, dtype=float)
    kinds = _features(count)
    ratios = _extrema_near_design(base, taus, 0.0, kinds)
    # z = 0: one solve, to locate the extrema; else from 0 up to z in steps of _DAMPING_STEP
    steps = max(1, math.ceil(z / _DAMPING_STEP - 1e-9)) if z > 0.0 else 0
    x = _EIProblem(count, 0.0, vtol).pack(base, taus, ratios)
    for damping in np.linspace(0.0, z, steps + 1):
        problem = _EIProblem(count, float(damping), vtol)
        x = problem.solve(x)
        problem.validate(x, name)
    amplitudes, solved_taus, _ = _EIProblem(count, z, vtol).unpack(x)
    if z == 0.0:
        # The closed form is exact; the solve above only located the extrema for validation.
        if not (np.allclose(amplitudes, base, rtol=0.0, atol=1e-9)
                and np.allclose(solved_taus, taus, rtol=0.0, atol=1e-9)):
            raise RuntimeError(f'{name}: undamped closed form does not meet the EI conditions')
        amplitudes, solved_taus = base, taus
    return tuple(amplitudes / np.sum(amplitudes)), tuple(solved_taus)


def _ei_family(name: str, mode: Mode, vtol: float) -> Shaper:
    design, reason = _ei_design_or_error(name, mode.damping, _check_vtol(vtol))
    if design is None:
        raise RuntimeError(reason)
    amplitudes, taus = design
    return Shaper(np.asarray(amplitudes), np.asarray(taus) / mode.omega)


def ei(mode: Mode, vtol: float = 0.05) -> Shaper:
    """
    Return the extra-insensitive shaper: 3 impulses, V = vtol at the design frequency, length ~Td.

    For damping > 0 the EI conditions are solved numerically; RuntimeError where that design
    does not exist (vtol = 0.05: damping above about 0.68).
    """
    return _ei_family('ei', mode, vtol)


def two_hump_ei(mode: Mode, vtol: float = 0.05) -> Shaper:
    """
    Return the two-hump EI shaper: 4 impulses, V = 0 at design, two humps of height vtol, ~1.5 Td.

    RuntimeError where the damped design does not exist (vtol = 0.05: damping above ~0.44).
    """
    return _ei_family('2hump_ei', mode, vtol)


def three_hump_ei(mode: Mode, vtol: float = 0.05) -> Shaper:
    """
    Return the three-hump EI shaper: 5 impulses, three humps of height vtol (one at design), ~2 Td.

    RuntimeError where the damped design does not exist (vtol = 0.05: damping above ~0.27).
    """
    return _ei_family('3hump_ei', mode, vtol)


# --- registry -----------------------------------------------------------------------------------
def _ignoring_vtol(factory: Callable[[Mode], Shaper]) -> Callable[[Mode, float], Shaper]:
    def make(mode: Mode, vtol: float = 0.05) -> Shaper:
        return factory(mode)
    make.__name__ = factory.__name__
    make.__doc__ = factory.__doc__
    return make


SHAPERS: Dict[str, Callable[[Mode, float], Shaper]] = {
    'zv': _ignoring_vtol(zv),
    'mzv': _ignoring_vtol(mzv),
    'zvd': _ignoring_vtol(zvd),
    'zvdd': _ignoring_vtol(zvdd),
    'ei': ei,
    '2hump_ei': two_hump_ei,
    '3hump_ei': three_hump_ei,
}
"""Shaper factories with the uniform signature (mode, vtol); vtol is ignored by ZV..ZVDD."""

SHAPER_NAMES: Tuple[str, ...] = ('none',) + tuple(SHAPERS)
"""Valid names for `shaper_for_modes`."""


def shaper_for_modes(name: str, modes: Sequence[Mode], vtol: float = 0.05) -> Shaper:
    """
    Return the convolution of the per-mode shapers `name` for all `modes`.

    'none' or no modes gives identity(); an unknown name raises ValueError.
    """
    if name not in SHAPER_NAMES:
        raise ValueError(f'unknown shaper {name!r}; valid names: {", ".join(SHAPER_NAMES)}')
    result = identity()
    if name == 'none':
        return result
    factory = SHAPERS[name]
    for mode in modes:
        result = result.convolve(factory(mode, vtol))
    return result
