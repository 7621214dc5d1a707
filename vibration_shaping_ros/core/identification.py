"""
Modal identification from free decays: frequency, damping, share and phase of each mode.

Model. Once the actuator is at rest, a window of one scalar signal is (THEORY.md,
"Identification from a free decay")

    y(t) = c + sum_i e^{-s_i tau} (a_i cos(wd_i tau) + b_i sin(wd_i tau)),   tau = t - t_start

with s_i = z_i w_i, wd_i = w_i sqrt(1 - z_i^2), f_i = w_i / (2 pi) and a constant c. Each mode's
amplitude at the window start is A_i = hypot(a_i, b_i) and its phase phi_i = atan2(-b_i, a_i)
(the term reads A_i e^{-s_i tau} cos(wd_i tau + phi_i)).

Method (per window, then combined):
1. Initial poles by the matrix pencil (Hua and Sarkar, "Matrix pencil method for estimating
   parameters of exponentially damped/undamped sinusoids in noise", IEEE Trans. ASSP 38(5),
   1990): the signal subspace of a Hankel matrix of the samples (pencil parameter L = n/3,
   inside their recommended n/3..n/2), then the shift invariance of its right singular vectors
   gives the poles e^{lambda dt}. Chosen over ERA (Juang and Pappa 1985), which for one output
   and one free decay is the same Hankel-subspace estimate, and over ESPRIT, which needs a
   covariance estimate: the pencil works from one short record, has no iteration, and comes
   close to the Cramer-Rao bound on its own at moderate SNR. It needs uniform samples, so it
   runs on a uniform grid of step r dt: for r = 1 the samples interpolated linearly at uniform
   instants; for r >= 2 local averages over [t0 + j r dt, t0 + (j + 1) r dt] (integrals of the
   samples' linear interpolant), smoothed by the kernel (1, 2, 1) / 4. An average of a damped
   exponential over a shifted interval is the same exponential with another complex
   amplitude, so the poles are kept (exactly on uniform samples, to the interpolation error on
   jittered ones) while content above the grid's Nyquist frequency is attenuated (zero at
   it). r = n / MAX_PENCIL_SAMPLES (rounded up), but the grid's rate stays >= RATE_FACTOR
   times the band's upper edge; a grid still longer is cut to its first MAX_PENCIL_SAMPLES
   points (the decay's strongest part). These poles are only a start.
2. Refinement by nonlinear least squares (scipy.optimize.least_squares, Levenberg-Marquardt,
   analytic Jacobian) of the model above on the TRUE sample instants, jittered or not: the
   maximum-likelihood estimate for white Gaussian noise, which reaches the Cramer-Rao bound
   when the fit is good (the benchmark measures how close,
   vibration_shaping_ros/tools/identification_benchmark.py).
3. Model order from the data: for K = 1..max_modes, the pencil of order 2K + 1 (K pole pairs
   and the constant; higher orders when it gives fewer than K valid poles, keeping the K of
   most energy) starts a K-mode fit; spurious modes are dropped from it and it is refitted
   until every mode oscillates and decays (wd > 0 and s > 0, so 0 < z < 1, with s above
   DECAY_SIGNIFICANCE standard errors: a sustained oscillation is no mode), lies in the band
   (BAND_MARGIN) and holds at least `min_share` of the signal's amplitude. Among these fits and
   the constant alone, the Bayesian information criterion n ln(RSS / n) + (4K + 1) ln n picks
   the number of modes (RSS floored at (1e-9 of the signal's range or peak)^2 per sample, so
   that noiseless records do not reward fitting round-off). The search stops after STOP_AFTER
   orders in a row that lower the criterion by less than 1; its fits are budgeted
   (SEARCH_EVALUATIONS, SEARCH_TOLERANCE) and the chosen one is run to convergence.
4. Several windows: the modes of each window are matched by frequency (the window with the
   most modes as the seed) and one fit with shared poles and per-window amplitudes, phases and
   constants gives the estimate; a mode's spread is the std (ddof 1) across the windows that
   hold it (>= `min_share` of the window's amplitude), each window refitted alone with its
   modes from there. With one window (or a mode only one window holds) the spread is a
   residual bootstrap (`bootstrap` replicates: the fitted model plus resampled, centred and
   rescaled residuals, each refitted by Gauss-Newton from the fit; it assumes white noise).
   Both are the spread of ONE window's estimate; the combined estimate's standard error is
   about std / sqrt(windows holding the mode).

Signal types. 'position' is the deflection (load encoder minus command): at rest it settles to
a constant (static deflection, encoder offset). 'acceleration' is an accelerometer on the link:
a constant too (gravity, sensor bias). Both fit the constant c and no trend: neither signal
drifts at rest, and a trend is nearly collinear with a slow, strongly damped mode (it would
buy a damping bias for nothing); remove a real drift before identifying. The poles are the same
for both. The reported share and phase are the DEFLECTION's for both: an acceleration amplitude
is w^2 times the deflection's and its phase 2 arg(-s + j wd) ahead (the second derivative of a
damped exponential), so the acceleration's amplitudes are divided by w_i^2 and its phases moved
back before the shares are formed. Identifying a motion's deflection or its acceleration hence
gives the same modes. An accelerometer sees high modes w^2 times stronger: a low mode may hold
a tiny share of the acceleration (and be dropped by `min_share`, which is applied to the
signal's own amplitudes) while holding most of the deflection. `WindowFit` keeps the signal's
own amplitudes and phases.

SNR. Peak SNR of a window: 20 log10(max |modal part of the fit| / residual RMS), the RMS with
the degrees of freedom taken off; `Identification.snr_db` is the median over the windows.

Refusals (IdentificationError, the reason in one line; never a silent guess): no window, a
window with fewer than MIN_SAMPLES samples (or fewer than 8 per fitted parameter), non-finite
samples, times not strictly increasing, a window shorter than MIN_PERIODS periods of the band's
lower edge, a sampling rate below RATE_FACTOR times the band's upper edge, no decaying mode in
the band (noise, a constant, or only sustained oscillations), every window's SNR below
`min_snr_db`. A window whose SNR is below it while others are not is left out, and the
modes are identified again from the others (`Identification.skipped` says which and why):
after a well-shaped move there is little vibration to measure, and that is no reason to refuse
what the other windows show.

Units: time in s, frequencies in Hz, angles in rad, amplitudes in the signal's unit.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike
from scipy.linalg import eigh
from scipy.optimize import least_squares

from .limits import Mode

SIGNALS = ('position', 'acceleration')
"""Signal types `identify` accepts."""

DEFAULT_BAND = (1.0, 100.0)
"""
Band searched by default (Hz): typical robot-joint and axis modes at controller rates of
~250 Hz and more. Its lower edge asks for windows of >= MIN_PERIODS / 1 Hz = 2 s; narrow it
for shorter windows or slower sampling.
"""

DEFAULT_MAX_MODES = 4
"""Most modes looked for by default: the 1 to 3 that matter for shaping, and one to spare."""

MIN_PERIODS = 2.0
"""Shortest window, in periods of the band's lower edge."""

RATE_FACTOR = 2.5
"""Lowest mean sampling rate, in multiples of the band's upper edge."""

MIN_SAMPLES = 64
"""Fewest samples in a window."""

SAMPLES_PER_PARAMETER = 8
"""Fewest samples per fitted parameter (1 + 4 max_modes) in a window."""

MAX_PENCIL_SAMPLES = 1000
"""Most points of the uniform grid the pencil runs on (its cost grows as n^3)."""

DECAY_SIGNIFICANCE = 3.0
"""A mode's decay rate s must exceed this many standard errors: a sustained oscillation (mains
hum, a limit cycle) is not a decaying mode."""

BAND_MARGIN = 0.05
"""Relative margin by which a mode may lie outside the band and be kept (a mode on an edge is
not lost to its own estimation error)."""

MATCH_TOLERANCE = 0.1
"""Largest relative frequency gap at which modes of two windows are taken as one."""

SEARCH_EVALUATIONS = 20
"""Most model evaluations of a fit during the order search (a fit of real modes converges in
about 4 to 10 from the pencil's poles; spurious ones wander)."""

SEARCH_TOLERANCE = 1e-6
"""Relative tolerances of the order search's fits; the chosen fit is then run to 1e-12."""

STOP_AFTER = 2
"""The order search stops after this many orders in a row that do not lower the criterion."""

BOOTSTRAP_ITERATIONS = 6
"""Most Gauss-Newton iterations of a bootstrap refit (it starts at the fit: 2 to 5 suffice;
each replicate stops once its poles move by less than 1e-9 of the largest |pole|)."""

_FLOOR = 1e-9
"""RSS floor of the order selection, as a fraction of the signal's range per sample."""


class IdentificationError(ValueError):
    """Identification refused; the message (one line) is the reason."""


@dataclass(frozen=True)
class IdentifiedMode:
    """
    One identified mode, combined over the windows.

    `frequency_hz` is the natural frequency f (Hz), not the damped one; `damping` the ratio z.
    `share` is the mode's part of the deflection amplitude at the window starts (summed over
    the windows; the shares of one identification sum to 1), `phase` (rad) the deflection's
    phase at the first window's start (module docstring: both are the deflection's for either
    signal type). `frequency_std_hz` and `damping_std` are the spread of one window's estimate:
    std across the windows holding the mode, or a residual bootstrap with one window (nan with
    bootstrap < 2).
    """

    frequency_hz: float
    damping: float
    share: float
    phase: float
    frequency_std_hz: float
    damping_std: float

    def mode(self) -> Mode:
        """Return the `Mode` (frequency, damping) the shapers take."""
        return Mode(self.frequency_hz, self.damping)


@dataclass(frozen=True)
class WindowFit:
    """
    One window's fitted model in the signal's own unit (for plots and residuals).

    `start`, `end` (s) are the window's first and last sample times; per mode (in the order of
    `Identification.modes`): `amplitudes` and `phases` (rad) of the SIGNAL at `start`,
    `decay_rates` s (1/s) and `damped_omegas` wd (rad/s), shared by every window. `offset` is
    the constant c, `noise` the residual RMS (degrees of freedom taken off), `snr_db` the
    window's peak SNR.
    """

    start: float
    end: float
    offset: float
    amplitudes: Tuple[float, ...]
    phases: Tuple[float, ...]
    decay_rates: Tuple[float, ...]
    damped_omegas: Tuple[float, ...]
    noise: float
    snr_db: float

    def response(self, times: ArrayLike) -> np.ndarray:
        """Evaluate the fitted model c + sum A e^{-s tau} cos(wd tau + phi) at `times` (s)."""
        tau = np.asarray(times, dtype=float) - self.start
        out = np.full(tau.shape, self.offset)
        for amp, phase, decay, damped in zip(self.amplitudes, self.phases, self.decay_rates,
                                             self.damped_omegas):
            out += amp * np.exp(-decay * tau) * np.cos(damped * tau + phase)
        return out


@dataclass(frozen=True)
class Identification:
    """
    Modes sorted by frequency, windows used, their median peak SNR (dB), one fit per window used.

    `used`: the indices (into the windows given) of the windows used, in order, one per fit;
    `skipped`: one reason per window left out for its SNR.
    """

    modes: Tuple[IdentifiedMode, ...]
    used: Tuple[int, ...]
    snr_db: float
    fits: Tuple[WindowFit, ...]
    skipped: Tuple[str, ...] = ()

    @property
    def windows(self) -> int:
        """Return the number of windows used."""
        return len(self.used)


# --------------------------------------------------------------------------- the model
@dataclass
class _Data:
    """Windows as times from their start (tau), values, start and end times."""

    taus: List[np.ndarray]
    values: List[np.ndarray]
    starts: List[float]
    ends: List[float]

    def subset(self, index: int) -> '_Data':
        return self.subsets([index])

    def subsets(self, indices: Sequence[int]) -> '_Data':
        return _Data([self.taus[i] for i in indices], [self.values[i] for i in indices],
                     [self.starts[i] for i in indices], [self.ends[i] for i in indices])


@dataclass
class _Fit:
    """
    Shared poles s, wd (K,), per-window linear parts (W, 1 + 2K): c, a_1..a_K, b_1..b_K.

    `rss` per window; `decay_std` the standard error of each s (linearised at the fit).
    """

    decay: np.ndarray
    damped: np.ndarray
    linear: np.ndarray
    rss: np.ndarray
    decay_std: np.ndarray

    @property
    def count(self) -> int:
        return len(self.decay)

    def amplitudes(self) -> np.ndarray:
        """Amplitudes A (W, K) at the window starts."""
        k = self.count
        return np.hypot(self.linear[:, 1:1 + k], self.linear[:, 1 + k:])

    def shares(self) -> np.ndarray:
        """Each mode's part of the signal amplitude, summed over the windows."""
        totals = self.amplitudes().sum(axis=0)
        return totals / max(totals.sum(), np.finfo(float).tiny)


def _basis(tau: np.ndarray, decay: np.ndarray, damped: np.ndarray) -> Tuple[np.ndarray, ...]:
    """e^{-s tau} cos(wd tau) and e^{-s tau} sin(wd tau), shape (..., n, K) for s (..., K)."""
    poles = np.exp(tau[:, None] * (1j * damped - decay)[..., None, :])
    return poles.real, poles.imag


def _window_terms(tau: np.ndarray, decay: np.ndarray, damped: np.ndarray,
                  linear: np.ndarray) -> Tuple[np.ndarray, ...]:
    """Model (..., n) and its derivatives by s and wd (..., n, K) of one window."""
    k = decay.shape[-1]
    ec, es = _basis(tau, decay, damped)
    a, b = linear[..., None, 1:1 + k], linear[..., None, 1 + k:]
    model = linear[..., :1] + np.sum(ec * a + es * b, axis=-1)
    d_decay = -tau[:, None] * (ec * a + es * b)
    d_damped = tau[:, None] * (ec * b - es * a)
    return model, d_decay, d_damped, ec, es


class _Problem:
    """Least-squares problem of K shared poles over the windows; x = (s, wd, linear...)."""

    def __init__(self, data: _Data, count: int) -> None:
        self.data = data
        self.k = count
        self.width = 1 + 2 * count
        self.rows = np.cumsum([0] + [len(tau) for tau in data.taus])
        self._x: Optional[np.ndarray] = None
        self._terms: List[Tuple[np.ndarray, ...]] = []

    def unpack(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = self.k
        return x[:k], x[k:2 * k], x[2 * k:].reshape(-1, self.width)

    def terms(self, x: np.ndarray) -> List[Tuple[np.ndarray, ...]]:
        """Per window model and derivatives at x (kept for the Jacobian at the same x)."""
        if self._x is None or not np.array_equal(x, self._x):
            decay, damped, linear = self.unpack(x)
            self._terms = [_window_terms(tau, decay, damped, linear[w])
                           for w, tau in enumerate(self.data.taus)]
            self._x = x.copy()
        return self._terms

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([terms[0] - values
                               for terms, values in zip(self.terms(x), self.data.values)])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        k, width = self.k, self.width
        jac = np.zeros((self.rows[-1], len(x)))
        for w, (_, d_decay, d_damped, ec, es) in enumerate(self.terms(x)):
            rows = slice(self.rows[w], self.rows[w + 1])
            col = 2 * k + w * width
            jac[rows, :k] = d_decay
            jac[rows, k:2 * k] = d_damped
            jac[rows, col] = 1.0
            jac[rows, col + 1:col + 1 + k] = ec
            jac[rows, col + 1 + k:col + width] = es
        return jac


def _linear_fit(data: _Data, decay: np.ndarray, damped: np.ndarray) -> np.ndarray:
    """Best linear parts (W, 1 + 2K) for given poles (linear least squares per window)."""
    rows = []
    for tau, values in zip(data.taus, data.values):
        ec, es = _basis(tau, decay, damped)
        design = np.column_stack([np.ones_like(tau), ec, es])
        rows.append(np.linalg.lstsq(design, values, rcond=None)[0])
    return np.array(rows)


def _rss(data: _Data, decay: np.ndarray, damped: np.ndarray,
         linear: np.ndarray) -> np.ndarray:
    return np.array([np.sum((_window_terms(tau, decay, damped, linear[w])[0]
                             - values) ** 2)
                     for w, (tau, values) in enumerate(zip(data.taus, data.values))])


def _refine(data: _Data, decay: np.ndarray, damped: np.ndarray, search: bool = False) -> _Fit:
    """
    Nonlinear least squares of the K-mode model on the true instants, from (s, wd).

    `search`: the order search's looser, budgeted fit (SEARCH_TOLERANCE, SEARCH_EVALUATIONS).
    """
    decay = np.asarray(decay, dtype=float)
    damped = np.asarray(damped, dtype=float)
    linear = _linear_fit(data, decay, damped)
    decay_std = np.zeros(len(decay))
    if len(decay):
        problem = _Problem(data, len(decay))
        x0 = np.concatenate([decay, damped, linear.ravel()])
        tol = SEARCH_TOLERANCE if search else 1e-12
        with np.errstate(over='ignore', invalid='ignore'):
            result = least_squares(problem.residuals, x0, jac=problem.jacobian, method='lm',
                                   x_scale='jac', ftol=tol, xtol=tol, gtol=tol,
                                   max_nfev=SEARCH_EVALUATIONS if search else None)
        decay_std = np.full(len(decay), np.inf)
        if np.all(np.isfinite(result.x)):
            decay, damped, linear = (part.copy() for part in problem.unpack(result.x))
            decay_std = _standard_errors(result.jac, 2.0 * result.cost)[:len(decay)]
        k = len(decay)
        flip = damped < 0.0                    # wd -> -wd with b -> -b is the same model
        damped[flip] *= -1.0
        linear[:, 1 + k:][:, flip] *= -1.0
    return _Fit(decay, damped, linear, _rss(data, decay, damped, linear), decay_std)


def _standard_errors(jac: np.ndarray, rss: float) -> np.ndarray:
    """Return the parameters' standard errors sqrt(diag(sigma^2 (J^T J)^-1))."""
    rows, cols = jac.shape
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0.0] = 1.0
    scaled = jac / norms
    with np.errstate(invalid='ignore', divide='ignore'):
        cov = np.linalg.pinv(scaled.T @ scaled) / np.outer(norms, norms)
        return np.sqrt(np.maximum(np.diag(cov), 0.0) * rss / max(rows - cols, 1))


def _frequency(decay: np.ndarray, damped: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Natural frequency f (Hz) and damping ratio z of poles -s +- j wd."""
    omega = np.hypot(decay, damped)
    return omega / (2.0 * math.pi), decay / np.maximum(omega, np.finfo(float).tiny)


def _valid(decay: np.ndarray, damped: np.ndarray, band: Tuple[float, float]) -> np.ndarray:
    """Decaying (s > 0), oscillating (wd > 0) and inside the band."""
    f, _ = _frequency(decay, damped)
    return ((decay > 0.0) & (damped > 0.0) & (f >= band[0] * (1.0 - BAND_MARGIN))
            & (f <= band[1] * (1.0 + BAND_MARGIN)))


def _kept(fit: _Fit, band: Tuple[float, float], min_share: float) -> np.ndarray:
    """Modes that are not spurious: decaying (significantly), in the band, >= `min_share`."""
    return (_valid(fit.decay, fit.damped, band) & (fit.shares() >= min_share)
            & (fit.decay > DECAY_SIGNIFICANCE * fit.decay_std))


def _clean(data: _Data, fit: _Fit, band: Tuple[float, float], min_share: float,
           search: bool = False) -> _Fit:
    """Drop spurious modes and refit, until none is left."""
    while fit.count:
        keep = _kept(fit, band, min_share)
        if np.all(keep):
            break
        fit = _refine(data, fit.decay[keep], fit.damped[keep], search)
    return fit


# --------------------------------------------------------------------------- initial poles
def _uniform(tau: np.ndarray, values: np.ndarray, band_high: float) -> Tuple[np.ndarray, float]:
    """Put the samples on a uniform grid (module docstring, step 1); return it and its step."""
    n = len(tau)
    dt = tau[-1] / (n - 1)
    ratio = max(1, min(math.ceil(n / MAX_PENCIL_SAMPLES),
                       math.floor(1.0 / (dt * RATE_FACTOR * band_high))))
    if ratio == 1:
        return np.interp(dt * np.arange(min(n, MAX_PENCIL_SAMPLES)), tau, values), dt
    step = ratio * dt
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1])
                                                * np.diff(tau))])
    edges = step * np.arange(min(int(tau[-1] / step * (1.0 + 1e-12)),
                                 MAX_PENCIL_SAMPLES + 2) + 1)
    means = np.diff(np.interp(edges, tau, integral)) / step
    return 0.25 * (means[:-2] + 2.0 * means[1:-1] + means[2:]), step


def _signal_subspace(x: np.ndarray, order: int) -> np.ndarray:
    """Right singular vectors (L + 1, order) of the Hankel matrix of x, strongest first."""
    cols = len(x) // 3 + 1
    hankel = sliding_window_view(x, cols)
    order = min(order, cols - 1)
    _, vectors = eigh(hankel.T @ hankel, subset_by_index=[cols - order, cols - 1])
    return vectors[:, ::-1]


def _pencil(vectors: np.ndarray, x: np.ndarray, step: float, order: int,
            band: Tuple[float, float], count: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return up to `count` valid poles (s, wd) of the pencil of `order`, the most energetic."""
    sub = vectors[:, :order]
    shift = np.linalg.lstsq(sub[:-1], sub[1:], rcond=None)[0]
    z = np.linalg.eigvals(shift)
    z = z[np.abs(z) > 0.0]
    lam = np.log(z.astype(complex)) / step
    decay, damped = -lam.real, lam.imag
    keep = np.flatnonzero(_valid(decay, damped, band))
    if len(keep) > count:                   # rank by energy in x (least-squares amplitudes)
        vander = z[None, :] ** np.arange(len(x))[:, None]
        amplitude = np.linalg.lstsq(vander, x.astype(complex), rcond=None)[0]
        energy = np.sum(np.abs(vander * amplitude) ** 2, axis=0)
        keep = keep[np.argsort(-energy[keep], kind='stable')[:count]]
    return decay[keep], damped[keep]


def _initial(vectors: np.ndarray, x: np.ndarray, step: float, count: int,
             band: Tuple[float, float]) -> Tuple[np.ndarray, np.ndarray]:
    """Start for a `count`-mode fit: the lowest pencil order with `count` valid poles."""
    best = (np.zeros(0), np.zeros(0))
    for order in range(2 * count + 1, vectors.shape[1] + 1):
        decay, damped = _pencil(vectors, x, step, order, band, count)
        if len(decay) > len(best[0]):
            best = (decay, damped)
        if len(decay) == count:
            break
    return best


# --------------------------------------------------------------------------- selection
def _bic(fit: _Fit, n: int, floor: float) -> float:
    return float(n * math.log(max(float(fit.rss.sum()), floor) / n)
                 + (1 + 4 * fit.count) * math.log(n))


def _select(data: _Data, band: Tuple[float, float], max_modes: int,
            min_share: float) -> _Fit:
    """Model order and fit of one window (module docstring, steps 1 to 3)."""
    tau, values = data.taus[0], data.values[0]
    n = len(tau)
    scale = max(float(np.ptp(values)), float(np.max(np.abs(values))))
    floor = n * (_FLOOR * scale) ** 2 + np.finfo(float).tiny
    x, step = _uniform(tau, values, band[1])
    vectors = _signal_subspace(x, 2 * max_modes + 4)
    best = _refine(data, np.zeros(0), np.zeros(0))
    misses = 0
    for count in range(1, max_modes + 1):
        decay, damped = _initial(vectors, x, step, count, band)
        fit = best
        if len(decay):
            fit = _refine(data, decay, damped, search=True)
            # with no more real modes than the best fit, its refit would only find that again
            fit = (_clean(data, fit, band, min_share, search=True)
                   if np.count_nonzero(_kept(fit, band, min_share)) > best.count else best)
        if _bic(fit, n, floor) < _bic(best, n, floor) - 1.0:
            best, misses = fit, 0
        else:
            misses += 1
            if misses == STOP_AFTER:
                break
    if best.count:
        best = _clean(data, _refine(data, best.decay, best.damped), band, min_share)
    return best


def _merge(fits: Sequence[_Fit], snrs: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Poles of the per-window fits matched by frequency; the medians of each group."""
    seed = max(range(len(fits)), key=lambda w: (fits[w].count, snrs[w]))
    groups = [[(s, wd)] for s, wd in zip(fits[seed].decay, fits[seed].damped)]
    for w, fit in enumerate(fits):
        if w == seed:
            continue
        taken = set()
        for s, wd in zip(fit.decay, fit.damped):
            logs = np.array([math.log(math.hypot(*np.median(g, axis=0))) for g in groups])
            gaps = np.abs(logs - math.log(math.hypot(s, wd)))
            best = int(np.argmin(gaps)) if len(groups) else -1
            spacing = np.diff(np.sort(logs))
            tolerance = min(MATCH_TOLERANCE, 0.5 * float(spacing.min()) if len(spacing)
                            else MATCH_TOLERANCE)
            if best >= 0 and gaps[best] <= tolerance and best not in taken:
                groups[best].append((s, wd))
                taken.add(best)
            else:
                groups.append([(s, wd)])
                taken.add(len(groups) - 1)
    poles = np.array([np.median(g, axis=0) for g in groups]).reshape(-1, 2)
    return poles[:, 0], poles[:, 1]


# --------------------------------------------------------------------------- spread
def _gauss_newton(tau: np.ndarray, draws: np.ndarray, theta: np.ndarray,
                  k: int) -> np.ndarray:
    """One Gauss-Newton step for each row of theta (b, 1 + 4K) against draws (b, n)."""
    params = theta.shape[1]
    decay, damped, linear = theta[:, :k], theta[:, k:2 * k], theta[:, 2 * k:]
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        model, d_decay, d_damped, ec, es = _window_terms(tau, decay, damped, linear)
        jac = np.concatenate([d_decay, d_damped, np.ones(model.shape + (1,)), ec, es], axis=-1)
        normal = np.matmul(jac.transpose(0, 2, 1), jac)
        gradient = np.matmul(jac.transpose(0, 2, 1), (draws - model)[..., None])[..., 0]
        scale = np.sqrt(np.maximum(np.einsum('bpp->bp', normal), np.finfo(float).tiny))
        scaled = normal / (scale[:, :, None] * scale[:, None, :]) + 1e-10 * np.eye(params)
    step = np.full_like(theta, np.nan)
    finite = np.all(np.isfinite(scaled), axis=(1, 2)) & np.all(np.isfinite(gradient), axis=1)
    if np.any(finite):
        step[finite] = np.linalg.solve(scaled[finite],
                                       (gradient[finite] / scale[finite])[..., None])[..., 0]
    return step / scale


def _bootstrap(data: _Data, fit: _Fit, count: int,
               rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """Std of f and z over `count` residual-bootstrap refits (Gauss-Newton from the fit)."""
    k = fit.count
    tau, values = data.taus[0], data.values[0]
    n = len(tau)
    params = 1 + 4 * k
    model = _window_terms(tau, fit.decay, fit.damped, fit.linear[0])[0]
    residual = values - model
    residual = (residual - residual.mean()) * math.sqrt(n / max(n - params, 1))
    draws = model + residual[rng.integers(0, n, size=(count, n))]
    theta = np.tile(np.concatenate([fit.decay, fit.damped, fit.linear[0]]), (count, 1))
    chunk = max(1, int(4e6 // (n * params)))
    scale = float(np.max(np.hypot(fit.decay, fit.damped)))
    active = np.arange(count)                 # replicates still moving
    for _ in range(BOOTSTRAP_ITERATIONS):
        steps = np.concatenate([_gauss_newton(tau, draws[rows], theta[rows], k)
                                for rows in np.array_split(active, -(-len(active) // chunk))])
        theta[active] += steps
        moving = ~(np.max(np.abs(steps[:, :2 * k]), axis=1) < 1e-9 * scale)
        active = active[moving & np.all(np.isfinite(theta[active]), axis=1)]
        if not len(active):
            break
    freq, damping = _frequency(theta[:, :k], np.abs(theta[:, k:2 * k]))
    ok = np.all(np.isfinite(theta), axis=1)
    if np.count_nonzero(ok) < 2:
        return np.full(k, np.nan), np.full(k, np.nan)
    return np.std(freq[ok], axis=0, ddof=1), np.std(damping[ok], axis=0, ddof=1)


def _spread(data: _Data, fit: _Fit, bootstrap: int, min_share: float,
            rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """
    Std of f and z of one window's estimate, per mode.

    Across the windows that hold the mode (>= min_share of the window's amplitude), each
    refitted alone with the modes it holds; a mode held by one window only gets that window's
    bootstrap (nan with bootstrap < 2).
    """
    k = fit.count
    amplitudes = fit.amplitudes()
    held = amplitudes >= min_share * amplitudes.sum(axis=1, keepdims=True)
    if len(data.taus) == 1:
        held[:] = False
    freq = np.full(held.shape, np.nan)
    damping = np.full(held.shape, np.nan)
    for w, modes in enumerate(held):
        if np.any(modes):
            one = _refine(data.subset(w), fit.decay[modes], fit.damped[modes])
            freq[w, modes], damping[w, modes] = _frequency(one.decay, one.damped)
    counts = held.sum(axis=0)
    freq_std, damping_std = np.full(k, np.nan), np.full(k, np.nan)
    for i in np.flatnonzero(counts >= 2):
        freq_std[i] = np.std(freq[held[:, i], i], ddof=1)
        damping_std[i] = np.std(damping[held[:, i], i], ddof=1)
    alone = np.flatnonzero(counts < 2)
    if len(alone) and bootstrap >= 2:
        w = int(np.argmax(amplitudes[:, alone].sum(axis=1))) if len(data.taus) > 1 else 0
        modes = held[w] | np.isin(np.arange(k), alone)
        one = _refine(data.subset(w), fit.decay[modes], fit.damped[modes])
        boot_f, boot_z = _bootstrap(data.subset(w), one, bootstrap, rng)
        index = np.flatnonzero(modes)
        for i in alone:
            j = int(np.flatnonzero(index == i)[0])
            freq_std[i], damping_std[i] = boot_f[j], boot_z[j]
    return freq_std, damping_std


# --------------------------------------------------------------------------- checks
def _prepare(windows: Sequence[Tuple[ArrayLike, ArrayLike]], band: Tuple[float, float],
             max_modes: int) -> _Data:
    """Validate the windows (module docstring, refusals) and make times start at 0."""
    if len(windows) == 0:
        raise IdentificationError('no window given')
    needed = max(MIN_SAMPLES, SAMPLES_PER_PARAMETER * (1 + 4 * max_modes))
    data = _Data([], [], [], [])
    for index, window in enumerate(windows):
        try:
            times, values = window
            t = np.asarray(times, dtype=float).reshape(-1)
            y = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise IdentificationError(f'window {index}: expected (times, values) arrays of '
                                      'numbers') from None
        if len(t) != len(y):
            raise IdentificationError(f'window {index}: {len(t)} times but {len(y)} values')
        if len(t) < needed:
            raise IdentificationError(f'window {index}: {len(t)} samples, at least {needed} '
                                      f'needed (for max_modes = {max_modes})')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise IdentificationError(f'window {index}: non-finite samples (NaN or inf)')
        if np.any(np.diff(t) <= 0.0):
            raise IdentificationError(f'window {index}: times are not strictly increasing')
        duration = float(t[-1] - t[0])
        if duration < MIN_PERIODS / band[0]:
            raise IdentificationError(
                f'window {index} lasts {duration:.3g} s, shorter than {MIN_PERIODS:g} periods '
                f"of the band's lower edge {band[0]:g} Hz ({MIN_PERIODS / band[0]:.3g} s): "
                'record longer or raise band[0]')
        rate = (len(t) - 1) / duration
        if rate < RATE_FACTOR * band[1]:
            steps = np.diff(t)
            gap = int(np.argmax(steps))
            lost = (f' (samples lost: its median step is {1e3 * np.median(steps):.3g} ms, but '
                    f'{steps[gap]:.3g} s pass without one from {t[gap]:.6g} s)'
                    if steps[gap] > 10.0 * np.median(steps) else '')
            raise IdentificationError(
                f'window {index}: sampling rate {rate:.5g} Hz is below {RATE_FACTOR:g} x the '
                f"band's upper edge {band[1]:g} Hz{lost}: lower band[1] to at most "
                f'{math.floor(100.0 * rate / RATE_FACTOR) / 100.0:g} Hz')
        data.taus.append(t - t[0])
        data.values.append(y)
        data.starts.append(float(t[0]))
        data.ends.append(float(t[-1]))
    return data


def _check_options(signal: str, band: Tuple[float, float], max_modes: int, min_share: float,
                   min_snr_db: float, bootstrap: int) -> Tuple[float, float]:
    if signal not in SIGNALS:
        raise IdentificationError(f"signal must be one of {', '.join(SIGNALS)}, got {signal!r}")
    try:
        low, high = (float(edge) for edge in band)
    except (TypeError, ValueError):
        raise IdentificationError(f'band must be (low_hz, high_hz), got {band!r}') from None
    if not (0.0 < low < high < math.inf):
        raise IdentificationError(f'band must satisfy 0 < low < high < inf, got {band!r}')
    if not (isinstance(max_modes, (int, np.integer)) and max_modes >= 1):
        raise IdentificationError(f'max_modes must be an integer >= 1, got {max_modes!r}')
    if not 0.0 <= min_share < 1.0:
        raise IdentificationError(f'min_share must satisfy 0 <= min_share < 1, got '
                                  f'{min_share!r}')
    if not math.isfinite(min_snr_db):
        raise IdentificationError(f'min_snr_db must be finite, got {min_snr_db!r}')
    if not (isinstance(bootstrap, (int, np.integer)) and bootstrap >= 0):
        raise IdentificationError(f'bootstrap must be an integer >= 0, got {bootstrap!r}')
    return low, high


def _no_mode(band: Tuple[float, float]) -> str:
    return (f'no decaying mode found in the band {band[0]:g}-{band[1]:g} Hz: the windows look '
            'like noise, a constant or sustained oscillations, not a free decay')


# --------------------------------------------------------------------------- entry point
def identify(windows: Sequence[Tuple[ArrayLike, ArrayLike]], *, signal: str = 'position',
             band: Tuple[float, float] = DEFAULT_BAND, max_modes: int = DEFAULT_MAX_MODES,
             min_share: float = 0.01, min_snr_db: float = 10.0, bootstrap: int = 100,
             seed: int = 0) -> Identification:
    """
    Identify the modes of free-decay windows of one scalar signal (module docstring).

    `windows`: (times s, values) pairs, times strictly increasing, uniform or jittered, each
    window starting once the actuator is at rest. `signal`: 'position' (deflection) or
    'acceleration'. `band` (Hz): natural frequencies looked for. `max_modes`: most modes.
    `min_share`: smallest share of the signal's amplitude a mode may hold. `min_snr_db`:
    lowest peak SNR of a window used (weaker ones are left out; all weak: refused).
    `bootstrap`: replicates of the one-window spread (0: no spread, std = nan), seeded by
    `seed` (results are deterministic).
    Raises IdentificationError (a ValueError) with the reason when it cannot answer.
    """
    band = _check_options(signal, band, max_modes, min_share, min_snr_db, bootstrap)
    data = _prepare(windows, band, int(max_modes))
    kept = list(range(len(data.taus)))
    skipped: List[str] = []
    while True:
        used = data.subsets(kept)
        fit = _combined_fit(used, band, int(max_modes), min_share)
        snrs, noises = _peak_snr(used, fit)
        weak = np.flatnonzero(snrs < min_snr_db)
        reasons = [f'window {kept[w]}: peak SNR {snrs[w]:.1f} dB is below min_snr_db = '
                   f'{min_snr_db:g} dB' for w in weak]
        if len(weak) == len(kept):
            worst = int(np.argmax(snrs))  # the best window's reason: none is better
            raise IdentificationError(reasons[worst] + (
                ' (and every other window)' if len(kept) > 1 else '')
                + ': the decay is too weak against the noise')
        if not len(weak):
            break
        skipped += reasons  # weak windows (a well-shaped move leaves little to measure)
        weak_set = set(weak.tolist())
        kept = [w for i, w in enumerate(kept) if i not in weak_set]
    freq_std, damping_std = _spread(used, fit, int(bootstrap), min_share,
                                    np.random.default_rng(seed))
    return _result(used, fit, signal, snrs, noises, freq_std, damping_std, tuple(kept),
                   tuple(skipped))


def _combined_fit(data: _Data, band: Tuple[float, float], max_modes: int,
                  min_share: float) -> _Fit:
    """Fit the modes of every window together (module docstring, steps 1 to 4), by frequency."""
    singles = [_select(data.subset(w), band, max_modes, min_share)
               for w in range(len(data.taus))]
    if all(fit.count == 0 for fit in singles):
        raise IdentificationError(_no_mode(band))
    if len(singles) == 1:
        fit = singles[0]
    else:
        peaks = [_peak_snr(data.subset(w), one)[0] for w, one in enumerate(singles)]
        fit = _clean(data, _refine(data, *_merge(singles, peaks)), band, min_share)
        if fit.count == 0:
            raise IdentificationError(_no_mode(band))
    order = np.argsort(np.hypot(fit.decay, fit.damped), kind='stable')
    k = fit.count
    return _Fit(fit.decay[order], fit.damped[order],
                fit.linear[:, np.concatenate([[0], 1 + order, 1 + k + order])], fit.rss,
                fit.decay_std[order])


def _peak_snr(data: _Data, fit: _Fit) -> Tuple[np.ndarray, np.ndarray]:
    """Peak SNR (dB) and residual RMS of each window."""
    snrs, noises = [], []
    params = 1 + 2 * fit.count + 2 * fit.count / len(data.taus)
    for w, tau in enumerate(data.taus):
        modal = _window_terms(tau, fit.decay, fit.damped, fit.linear[w])[0] - fit.linear[w, 0]
        noise = math.sqrt(fit.rss[w] / max(len(tau) - params, 1.0))
        peak = float(np.max(np.abs(modal))) if fit.count else 0.0
        noise = max(noise, _FLOOR * peak, np.finfo(float).tiny)
        snrs.append(20.0 * math.log10(max(peak, np.finfo(float).tiny) / noise))
        noises.append(noise)
    return np.array(snrs), np.array(noises)


def _result(data: _Data, fit: _Fit, signal: str, snrs: np.ndarray, noises: np.ndarray,
            freq_std: np.ndarray, damping_std: np.ndarray, kept: Tuple[int, ...],
            skipped: Tuple[str, ...]) -> Identification:
    k = fit.count
    freq, damping = _frequency(fit.decay, fit.damped)
    amplitudes = fit.amplitudes()
    phases = np.arctan2(-fit.linear[:, 1 + k:], fit.linear[:, 1:1 + k])
    deflection, deflection_phase = amplitudes, phases
    if signal == 'acceleration':
        omega2 = fit.decay ** 2 + fit.damped ** 2
        deflection = amplitudes / omega2
        deflection_phase = phases - 2.0 * np.arctan2(fit.damped, -fit.decay)
    totals = deflection.sum(axis=0)
    shares = totals / totals.sum()
    first = np.angle(np.exp(1j * deflection_phase[0]))
    modes = tuple(IdentifiedMode(float(freq[i]), float(damping[i]), float(shares[i]),
                                 float(first[i]), float(freq_std[i]), float(damping_std[i]))
                  for i in range(k))
    fits = tuple(WindowFit(data.starts[w], data.ends[w], float(fit.linear[w, 0]),
                           tuple(map(float, amplitudes[w])), tuple(map(float, phases[w])),
                           tuple(map(float, fit.decay)), tuple(map(float, fit.damped)),
                           float(noises[w]), float(snrs[w]))
                 for w in range(len(data.taus)))
    return Identification(modes, kept, float(np.median(snrs)), fits, skipped)
