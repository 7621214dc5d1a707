"""
Accuracy benchmark of the modal identification (core/identification.py) and of two shortcuts.

The shortcuts users try first (FFT peak + half-power bandwidth, logarithmic decrement) run side
by side on the same signals.

Signals: exact free decays of FlexibleAxis.from_modes (its closed-form free response from a
modal state; the acceleration is the rate output of the free response from A x0, which is e''
exactly), or the rest after a ruckig move simulated exactly (metrics.simulate_motion); sampled
at RATE_HZ with jittered instants (std JITTER_S, clipped at 0.4 sample periods), white Gaussian
noise. Seeded: one seed gives one report.

1. Cases: 1 to 3 modes, 1 to 40 Hz, damping 0.005 to 0.2, DURATION_S windows, noise std NOISE
   (1 %) of the initial amplitude (the sum of the modes' amplitudes in the signal), TRIALS
   trials each, identify() with its defaults. A case passes when every trial finds every mode
   holding >= 5 % of the signal's amplitude with a frequency error < 0.3 % and a damping error
   < max(10 % of z, 0.003) (TARGETS), and no extra mode holding >= 5 %.
2. Efficiency: one mode at peak SNR A / sigma = 10, 30, 100, EFFICIENCY_TRIALS trials: the RMS
   errors of f and z over their Cramer-Rao bound (THEORY.md: J = (1/sigma^2) sum g_k g_k^T with
   g_k the gradient of y(t_k) with respect to (A, phi, s, wd), CRB = J^-1, f and z by the delta
   method; averaged over the trials' phases and instants), target <= 1.5; and the one-window
   bootstrap std (the first BOOTSTRAP_TRIALS trials) over the observed std of the estimates.
3. Baselines on the same signals (fft_half_power, log_decrement, as users apply them: the
   nominal sample rate, the raw values): their bias (mean error) and RMS error; the estimator's
   bias alongside.

Run: vibration-shaping identification-benchmark [--quick] [--json] [--seed N]
(OPENBLAS_NUM_THREADS=1 recommended: BLAS threads slow small products on a few cores).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, TextIO, Tuple

import numpy as np
from scipy.signal import find_peaks

from .tables import text_table
from ..core.flexible_axis import FlexibleAxis
from ..core.identification import IdentificationError, identify
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.metrics import simulate_motion

TARGETS = {'frequency': 0.003, 'damping_relative': 0.10, 'damping_absolute': 0.003,
           'share': 0.05, 'efficiency': 1.5}
"""Relative frequency error, damping error max(relative x z, absolute), smallest share a
target applies to, RMS error over the Cramer-Rao std."""

RATE_HZ = 1000.0
JITTER_S = 1e-4
DURATION_S = 3.0
NOISE = 0.01
TRIALS = 20
QUICK_TRIALS = 3
EFFICIENCY_TRIALS = 200
QUICK_EFFICIENCY_TRIALS = 20
BOOTSTRAP_TRIALS = 25
QUICK_BOOTSTRAP_TRIALS = 5
SNRS = (10.0, 30.0, 100.0)
MATCH = 0.1
"""Largest relative frequency gap at which an identified mode is matched to a true one."""


@dataclass(frozen=True)
class Case:
    """Modes (by frequency) with deflection amplitudes, or the rest after a ruckig move."""

    name: str
    modes: Tuple[Mode, ...]
    amplitudes: Tuple[float, ...] = ()
    signal: str = 'position'
    windows: int = 1
    move: bool = False


_THREE = (Mode(2.0, 0.01), Mode(9.0, 0.05), Mode(35.0, 0.1))
_MOVED = (Mode(6.0, 0.03), Mode(14.0, 0.05))

CASES = (
    Case('1 Hz z 0.005', (Mode(1.0, 0.005),), (1.0,)),
    Case('1 Hz z 0.2', (Mode(1.0, 0.2),), (1.0,)),
    Case('40 Hz z 0.005', (Mode(40.0, 0.005),), (1.0,)),
    Case('40 Hz z 0.2', (Mode(40.0, 0.2),), (1.0,)),
    Case('10 Hz z 0.05, accel', (Mode(10.0, 0.05),), (1.0,), 'acceleration'),
    Case('5 + 17 Hz', (Mode(5.0, 0.02), Mode(17.0, 0.05)), (0.7, 0.3)),
    Case('5 + 6 Hz (15 periods)', (Mode(5.0, 0.01), Mode(6.0, 0.02)), (0.5, 0.5)),
    Case('3.33 + 4 Hz (10 periods)', (Mode(10.0 / 3.0, 0.02), Mode(4.0, 0.03)), (0.5, 0.5)),
    Case('2 + 9 + 35 Hz', _THREE, (0.6, 0.3, 0.1)),
    Case('2 + 9 + 35 Hz, accel', _THREE, (0.6, 0.3, 0.1), 'acceleration'),
    Case('1.5 + 12 + 30 Hz, 3 windows', (Mode(1.5, 0.03), Mode(12.0, 0.02), Mode(30.0, 0.15)),
         (0.5, 0.3, 0.2), windows=3),
    Case('6 + 14 Hz after a move', _MOVED, move=True),
    Case('6 + 14 Hz after a move, accel', _MOVED, signal='acceleration', move=True),
)
"""Accuracy cases (section 1). Acceleration weighs a mode by w^2: in '2 + 9 + 35 Hz, accel'
the 2 Hz mode holds 1.6 % of the signal (no target applies to it)."""

EFFICIENCY_MODES = (Mode(10.0, 0.02), Mode(25.0, 0.1))
"""One-mode signals of the efficiency section."""

MOVE_LIMITS = JointLimits(0.5, 20.0, 2000.0)
MOVE_DISTANCE = 0.2
"""The move of the 'after a move' cases (joint unit): its rest holds about 80 / 20 % of the
deflection (43 / 57 % of the acceleration) in the 6 and 14 Hz modes."""


# --------------------------------------------------------------------------- signals
def modal_state(modes: Sequence[Mode], amplitudes: Sequence[float],
                phases: Sequence[float]) -> np.ndarray:
    """State (e_1, e_1', ...) of FlexibleAxis.from_modes with e_k = A e^{-s t} cos(wd t + phi)."""
    state = np.zeros(2 * len(modes))
    for k, (mode, amp, phase) in enumerate(zip(modes, amplitudes, phases)):
        state[2 * k] = amp * math.cos(phase)
        state[2 * k + 1] = -amp * (mode.decay_rate * math.cos(phase)
                                   + mode.damped_omega * math.sin(phase))
    return state


def free_decay(axis: FlexibleAxis, state: np.ndarray, tau: np.ndarray,
               signal: str) -> np.ndarray:
    """Deflection, or its second derivative (load acceleration at rest), tau s after `state`."""
    if signal == 'position':
        return axis.free_response(state, tau)[0]
    return axis.free_response(axis.a @ state, tau)[1]


def signal_amplitudes(axis: FlexibleAxis, state: np.ndarray, signal: str) -> np.ndarray:
    """Each mode's amplitude in the signal at the start (deflection x w^2 for acceleration)."""
    amplitude = axis.residual_envelope(state)
    if signal == 'acceleration':
        amplitude = amplitude * np.hypot(axis.decay_rates, axis.damped_omegas) ** 2
    return amplitude


def jittered_times(rng: np.random.Generator, duration: float = DURATION_S,
                   rate: float = RATE_HZ, jitter: float = JITTER_S) -> np.ndarray:
    """Nominal instants k / rate plus clipped Gaussian jitter; the first is 0."""
    n = int(round(duration * rate))
    offsets = np.clip(rng.normal(0.0, jitter, n), -0.4 / rate, 0.4 / rate)
    offsets[0] = 0.0
    return np.arange(n) / rate + offsets


def crb_std(windows: Sequence[Tuple[np.ndarray, np.ndarray, np.ndarray]], decay: np.ndarray,
            damped: np.ndarray, sigmas: Sequence[float]) -> Tuple[np.ndarray, np.ndarray]:
    """
    Cramer-Rao std of f (Hz) and z per mode: poles shared, (A, phi) per window.

    `windows` holds (tau, amplitudes, phases) of each window (signal units); sigmas the noise
    std of each. J = sum over samples of g g^T / sigma^2, g = d y / d(s, wd, A, phi).
    """
    k = len(decay)
    size = 2 * k + 2 * k * len(windows)
    info = np.zeros((size, size))
    for w, ((tau, amps, phases), sigma) in enumerate(zip(windows, sigmas)):
        env = np.exp(-np.outer(tau, decay))
        arg = np.outer(tau, damped) + phases
        cos, sin = env * np.cos(arg), env * np.sin(arg)
        grad = np.zeros((len(tau), size))
        grad[:, :k] = -tau[:, None] * amps * cos
        grad[:, k:2 * k] = -tau[:, None] * amps * sin
        col = 2 * k + 2 * k * w
        grad[:, col:col + k] = cos
        grad[:, col + k:col + 2 * k] = -amps * sin
        info += grad.T @ grad / sigma ** 2
    cov = np.linalg.inv(info)
    omega = np.hypot(decay, damped)
    f_std, z_std = np.zeros(k), np.zeros(k)
    for i in range(k):
        sub = cov[np.ix_([i, k + i], [i, k + i])]
        g_f = np.array([decay[i], damped[i]]) / (2.0 * math.pi * omega[i])
        g_z = np.array([damped[i] ** 2, -decay[i] * damped[i]]) / omega[i] ** 3
        f_std[i] = math.sqrt(g_f @ sub @ g_f)
        z_std[i] = math.sqrt(g_z @ sub @ g_z)
    return f_std, z_std


# --------------------------------------------------------------------------- baselines
def fft_half_power(tau: np.ndarray, values: np.ndarray,
                   near_hz: float) -> Tuple[float, float]:
    """
    FFT peak and half-power bandwidth, as usually done: nominal rate, mean removed, zero-padded.

    The peak is the largest bin within 15 % of `near_hz` (the baseline is told where to look),
    refined by a parabola through 3 bins; the half-power points are where the amplitude
    spectrum falls to peak / sqrt(2) on each side (linear interpolation);
    z = (f_right - f_left) / (2 f_peak), f = f_peak. NaN where a side never falls that low.
    """
    n = len(values)
    dt = tau[-1] / (n - 1)
    size = 16 * (1 << (n - 1).bit_length())
    spectrum = np.abs(np.fft.rfft(values - np.mean(values), size))
    df = 1.0 / (size * dt)
    lo, hi = int(0.85 * near_hz / df), int(math.ceil(1.15 * near_hz / df)) + 1
    k = lo + int(np.argmax(spectrum[lo:hi]))
    left, mid, right = spectrum[k - 1], spectrum[k], spectrum[k + 1]
    curvature = left - 2.0 * mid + right
    peak_hz = (k + (0.5 * (left - right) / curvature if curvature < 0.0 else 0.0)) * df
    half = mid / math.sqrt(2.0)
    edges = []
    for direction in (-1, 1):
        j = k
        while 0 < j < len(spectrum) - 1 and spectrum[j] >= half:
            j += direction
        if spectrum[j] >= half:
            return peak_hz, math.nan
        inner = j - direction
        frac = (spectrum[inner] - half) / (spectrum[inner] - spectrum[j])
        edges.append((inner + direction * frac) * df)
    return peak_hz, (edges[1] - edges[0]) / (2.0 * peak_hz)


def log_decrement(tau: np.ndarray, values: np.ndarray,
                  near_hz: float) -> Tuple[float, float]:
    """
    Logarithmic decrement, as usually done: successive maxima of the raw signal.

    Maxima at least 0.7 periods of `near_hz` apart (scipy.signal.find_peaks), kept from the
    first while above 10 % of it; ln(height) against time by least squares gives s, the mean
    spacing gives wd; delta = s Td, z = delta / sqrt(4 pi^2 + delta^2), f = wd / (2 pi) (the
    damped frequency, as read). NaN with fewer than two maxima.
    """
    dt = tau[-1] / (len(tau) - 1)
    peaks, _ = find_peaks(values, distance=max(1, int(0.7 / (near_hz * dt))))
    heights = values[peaks]
    if len(heights) < 2 or heights[0] <= 0.0:
        return math.nan, math.nan
    below = np.flatnonzero(heights < 0.1 * heights[0])
    count = int(below[0]) if len(below) else len(heights)
    if count < 2:
        return math.nan, math.nan
    times = tau[peaks[:count]]
    slope = np.polyfit(times, np.log(heights[:count]), 1)[0]
    damped = 2.0 * math.pi * (count - 1) / (times[-1] - times[0])
    delta = -slope * 2.0 * math.pi / damped
    return damped / (2.0 * math.pi), delta / math.sqrt(4.0 * math.pi ** 2 + delta ** 2)


# --------------------------------------------------------------------------- one trial
def _match(true_hz: Sequence[float], found_hz: Sequence[float]) -> List[Optional[int]]:
    """Index of the identified mode nearest each true one (within MATCH), each used once."""
    used, out = set(), []
    for f in true_hz:
        gaps = [abs(g / f - 1.0) if j not in used else math.inf for j, g in enumerate(found_hz)]
        j = int(np.argmin(gaps)) if gaps else -1
        if j >= 0 and gaps[j] <= MATCH:
            used.add(j)
            out.append(j)
        else:
            out.append(None)
    return out


def _damping_limit(damping: float) -> float:
    return max(TARGETS['damping_relative'] * damping, TARGETS['damping_absolute'])


def _case_windows(case: Case, rng: np.random.Generator):
    """Make one trial's noisy windows and, per window, (tau, signal amplitudes, phases, sigma)."""
    axis = FlexibleAxis.from_modes(case.modes)
    windows, truth = [], []
    for w in range(case.windows):
        if case.move:
            motion = MotionPlanner('ruckig', MOVE_LIMITS).plan(0.0, MOVE_DISTANCE)
            state = simulate_motion(axis, motion).end_state
        else:
            scale = 1.0 if w == 0 else rng.uniform(0.5, 1.5)
            phases = rng.uniform(-math.pi, math.pi, len(case.modes))
            state = modal_state(case.modes, scale * np.array(case.amplitudes), phases)
        tau = jittered_times(rng)
        amps = signal_amplitudes(axis, state, case.signal)
        sigma = NOISE * float(amps.sum())
        values = free_decay(axis, state, tau, case.signal) + sigma * rng.standard_normal(len(tau))
        start = 10.0 * w
        windows.append((start + tau, values))
        signal_phases = _signal_phases(axis, state, case.signal)
        truth.append((tau, amps, signal_phases, sigma))
    return axis, windows, truth


def _signal_phases(axis: FlexibleAxis, state: np.ndarray, signal: str) -> np.ndarray:
    """Phase of each mode's term A e^{-s t} cos(wd t + phi) in the signal at the start."""
    modal = axis.mode_states(state if signal == 'position' else axis.a @ state)
    e, rate = modal[:, 0], modal[:, 1]
    s, wd = axis.decay_rates, axis.damped_omegas
    return np.arctan2(-(rate + s * e) / wd, e)


def run_case(case: Case, trials: int, rng: np.random.Generator) -> Dict[str, object]:
    """Section 1 for one case: per mode the errors over the trials, pass/fail, baselines."""
    k = len(case.modes)
    f_err = np.full((trials, k), np.nan)
    z_err = np.full((trials, k), np.nan)
    fft_err = np.full((trials, k, 2), np.nan)
    log_err = np.full((trials, 2), np.nan)
    crb_f, crb_z = np.zeros((trials, k)), np.zeros((trials, k))
    shares = np.zeros((trials, k))
    passed, refusals, extras, spent = 0, [], 0, 0.0
    true_hz = [m.frequency_hz for m in case.modes]
    for trial in range(trials):
        axis, windows, truth = _case_windows(case, rng)
        amps = np.sum([t[1] for t in truth], axis=0)
        shares[trial] = amps / amps.sum()
        std_f, std_z = crb_std([t[:3] for t in truth], axis.decay_rates, axis.damped_omegas,
                               [t[3] for t in truth])
        crb_f[trial], crb_z[trial] = std_f / np.array(true_hz), std_z
        tau0, values0 = truth[0][0], windows[0][1]
        for i, mode in enumerate(case.modes):
            f, z = fft_half_power(tau0, values0, mode.frequency_hz)
            fft_err[trial, i] = (f / mode.frequency_hz - 1.0, z - mode.damping)
        if k == 1:
            f, z = log_decrement(tau0, values0, fft_half_power(tau0, values0, true_hz[0])[0])
            log_err[trial] = (f / true_hz[0] - 1.0, z - case.modes[0].damping)
        began = time.perf_counter()
        try:
            result = identify(windows, signal=case.signal, bootstrap=0)
        except IdentificationError as error:
            refusals.append(str(error))
            spent += time.perf_counter() - began
            continue
        spent += time.perf_counter() - began
        found = [m.frequency_hz for m in result.modes]
        matched = _match(true_hz, found)
        ok = True
        for i, j in enumerate(matched):
            target = shares[trial, i] >= TARGETS['share']
            if j is None:
                ok = ok and not target
                continue
            f_err[trial, i] = found[j] / true_hz[i] - 1.0
            z_err[trial, i] = result.modes[j].damping - case.modes[i].damping
            if target:
                ok = ok and (abs(f_err[trial, i]) < TARGETS['frequency']
                             and abs(z_err[trial, i]) < _damping_limit(case.modes[i].damping))
        fit_amps = np.sum([fit.amplitudes for fit in result.fits], axis=0)
        fit_shares = fit_amps / fit_amps.sum()
        extra = [j for j in range(len(found)) if j not in matched]
        extras += len(extra)
        ok = ok and not any(fit_shares[j] >= TARGETS['share'] for j in extra)
        passed += int(ok)
    modes = []
    for i, mode in enumerate(case.modes):
        feasible = bool(2.0 * _rms(crb_f[:, i]) < TARGETS['frequency']
                        and 2.0 * _rms(crb_z[:, i]) < _damping_limit(mode.damping))
        modes.append({
            'frequency_hz': mode.frequency_hz, 'damping': mode.damping,
            'share': float(np.mean(shares[:, i])),
            'target': bool(np.min(shares[:, i]) >= TARGETS['share']),
            'found': int(np.count_nonzero(np.isfinite(f_err[:, i]))),
            'frequency_error_max': _nanmax_abs(f_err[:, i]),
            'frequency_error_rms': _nanrms(f_err[:, i]),
            'frequency_crb': _rms(crb_f[:, i]),
            'damping_error_max': _nanmax_abs(z_err[:, i]),
            'damping_error_rms': _nanrms(z_err[:, i]),
            'damping_crb': _rms(crb_z[:, i]),
            'damping_limit': _damping_limit(mode.damping),
            'feasible': feasible,
            'fft_frequency_bias': _nanmean(fft_err[:, i, 0]),
            'fft_damping_bias': _nanmean(fft_err[:, i, 1]),
            'fft_damping_rms': _nanrms(fft_err[:, i, 1]),
            'log_frequency_bias': _nanmean(log_err[:, 0]) if k == 1 else None,
            'log_damping_bias': _nanmean(log_err[:, 1]) if k == 1 else None,
            'log_damping_rms': _nanrms(log_err[:, 1]) if k == 1 else None})
    if passed == trials:
        verdict = 'PASS'
    elif any(m['target'] and not m['feasible'] for m in modes):
        verdict = 'MISS (CRB)'
    else:
        verdict = 'FAIL'
    return {'name': case.name, 'signal': case.signal, 'windows': case.windows,
            'trials': trials, 'passed': passed, 'verdict': verdict, 'refusals': refusals,
            'extra_modes': extras,
            'modes': modes, 'seconds_per_identify': spent / trials}


# --------------------------------------------------------------------------- efficiency
def run_efficiency(mode: Mode, snr: float, trials: int, bootstrap_trials: int,
                   rng: np.random.Generator) -> Dict[str, object]:
    """Section 2 (and 3) for one mode at peak SNR `snr` (amplitude 1, sigma 1 / snr)."""
    axis = FlexibleAxis.from_modes([mode])
    sigma = 1.0 / snr
    ours, fft, log = (np.full((trials, 2), np.nan) for _ in range(3))
    crb_var = np.zeros((trials, 2))
    boot = np.full((trials, 2), np.nan)
    refusals = []
    for trial in range(trials):
        tau = jittered_times(rng)
        phase = rng.uniform(-math.pi, math.pi)
        state = modal_state([mode], [1.0], [phase])
        values = free_decay(axis, state, tau, 'position') + sigma * rng.standard_normal(len(tau))
        std_f, std_z = crb_std([(tau, np.ones(1), np.array([phase]))], axis.decay_rates,
                               axis.damped_omegas, [sigma])
        crb_var[trial] = (std_f[0] ** 2, std_z[0] ** 2)
        f, z = fft_half_power(tau, values, mode.frequency_hz)
        fft[trial] = (f - mode.frequency_hz, z - mode.damping)
        f, z = log_decrement(tau, values, f)
        log[trial] = (f - mode.frequency_hz, z - mode.damping)
        try:
            result = identify([(tau, values)], bootstrap=100 if trial < bootstrap_trials else 0,
                              seed=trial)
        except IdentificationError as error:
            refusals.append(str(error))
            continue
        near = min(result.modes, key=lambda m: abs(m.frequency_hz - mode.frequency_hz))
        ours[trial] = (near.frequency_hz - mode.frequency_hz, near.damping - mode.damping)
        if len(result.modes) != 1:
            refusals.append(f'{len(result.modes)} modes found')
        if trial < bootstrap_trials:
            boot[trial] = (near.frequency_std_hz, near.damping_std)
    crb = np.sqrt(crb_var.mean(axis=0))
    observed = np.nanstd(ours, axis=0, ddof=1)
    row = {'frequency_hz': mode.frequency_hz, 'damping': mode.damping, 'snr': snr,
           'trials': trials, 'refusals': refusals,
           'crb_frequency_hz': float(crb[0]), 'crb_damping': float(crb[1]),
           'bootstrap_over_observed': [float(np.nanmean(boot[:, i]) / observed[i])
                                       for i in range(2)]}
    for name, errors in (('ours', ours), ('fft', fft), ('log', log)):
        row[name] = {'frequency_bias_hz': _nanmean(errors[:, 0]),
                     'damping_bias': _nanmean(errors[:, 1]),
                     'frequency_rms_over_crb': _nanrms(errors[:, 0]) / crb[0],
                     'damping_rms_over_crb': _nanrms(errors[:, 1]) / crb[1],
                     'failed': int(np.count_nonzero(~np.isfinite(errors[:, 1])))}
    return row


def _nanmean(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.mean(values)) if len(values) else math.nan


def _nanrms(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values ** 2))) if len(values) else math.nan


def _nanmax_abs(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.max(np.abs(values))) if len(values) else math.nan


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.asarray(values) ** 2)))


# --------------------------------------------------------------------------- run, report
def run(quick: bool = False, seed: int = 0,
        log: Optional[Callable[[str], None]] = None) -> Dict[str, object]:
    """Run the three sections; returns a JSON-ready report (module docstring)."""
    began = time.perf_counter()
    trials = QUICK_TRIALS if quick else TRIALS
    cases = []
    for index, case in enumerate(CASES):
        cases.append(run_case(case, trials, np.random.default_rng([seed, 1, index])))
        if log is not None:
            log(f'case {index + 1}/{len(CASES)} {case.name} '
                f'({time.perf_counter() - began:.1f} s)')
    efficiency = []
    eff_trials = QUICK_EFFICIENCY_TRIALS if quick else EFFICIENCY_TRIALS
    boot_trials = QUICK_BOOTSTRAP_TRIALS if quick else BOOTSTRAP_TRIALS
    for index, mode in enumerate(EFFICIENCY_MODES):
        for level, snr in enumerate(SNRS):
            rng = np.random.default_rng([seed, 2, index, level])
            efficiency.append(run_efficiency(mode, snr, eff_trials, boot_trials, rng))
            if log is not None:
                log(f'efficiency {mode.frequency_hz:g} Hz SNR {snr:g} '
                    f'({time.perf_counter() - began:.1f} s)')
    cases_met = all(c['verdict'] == 'PASS' for c in cases)
    efficiency_met = all(_worst_ratio(row) <= TARGETS['efficiency'] and not row['refusals']
                         for row in efficiency)
    return {'seed': seed, 'quick': quick, 'targets': dict(TARGETS),
            'rate_hz': RATE_HZ, 'jitter_s': JITTER_S, 'duration_s': DURATION_S,
            'noise': NOISE, 'cases': cases, 'efficiency': efficiency,
            'summary': {'cases_met': cases_met, 'efficiency_met': efficiency_met},
            'elapsed_s': time.perf_counter() - began}


def _pct(value: Optional[float], digits: int = 3) -> str:
    if value is None:
        return '-'
    return 'nan' if not math.isfinite(value) else f'{100.0 * value:.{digits}g}'


def _num(value: Optional[float], digits: int = 3) -> str:
    if value is None:
        return '-'
    return 'nan' if not math.isfinite(value) else f'{value:.{digits}g}'


def _ratio(value: float, reference: float) -> float:
    return value / reference if reference > 0.0 else math.nan


def _worst_ratio(row: Dict[str, object]) -> float:
    return max(row['ours']['frequency_rms_over_crb'], row['ours']['damping_rms_over_crb'])


def format_report(report: Dict[str, object]) -> str:
    """Format the report as text: the cases, the efficiency table, the baselines, verdicts."""
    t = report['targets']
    out = [f'Modal identification benchmark (seed {report["seed"]}'
           f'{", quick" if report["quick"] else ""}): {report["rate_hz"]:g} Hz sampling, '
           f'jitter {1e3 * report["jitter_s"]:g} ms std, {report["duration_s"]:g} s windows, '
           f'noise {100 * report["noise"]:g} % of the initial amplitude.',
           f'Targets: |f error| < {100 * t["frequency"]:g} %, |z error| < '
           f'max({100 * t["damping_relative"]:g} % z, {t["damping_absolute"]:g}) for every '
           f'mode holding >= {100 * t["share"]:g} % of the signal, no extra mode; RMS error '
           f'<= {t["efficiency"]:g} x the Cramer-Rao std.', '',
           '1. Cases: max errors over the trials (f in %, z absolute), RMS error / Cramer-Rao '
           'std (CRB), the target limits, "2CRB" = 2 x CRB std below both limits (an efficient '
           'estimator then meets them in ~95 % of trials); FFT-HP = FFT peak + half-power, '
           'log-dec = logarithmic decrement: mean errors:']
    lines = []
    for case in report['cases']:
        for i, mode in enumerate(case['modes']):
            verdict = f'{case["passed"]}/{case["trials"]} {case["verdict"]}' if i == 0 else ''
            lines.append([
                case['name'] if i == 0 else '',
                f'{mode["frequency_hz"]:.4g}', f'{mode["damping"]:g}',
                f'{100 * mode["share"]:.0f}' + ('' if mode['target'] else '*'),
                _pct(mode['frequency_error_max']),
                _num(_ratio(mode['frequency_error_rms'], mode['frequency_crb']), 2),
                _num(mode['damping_error_max']),
                _num(_ratio(mode['damping_error_rms'], mode['damping_crb']), 2),
                f'{100 * t["frequency"]:g} / {mode["damping_limit"]:.3g}',
                'yes' if mode['feasible'] else 'NO', verdict,
                _pct(mode['fft_frequency_bias']), _num(mode['fft_damping_bias']),
                _num(mode['log_damping_bias'])])
    out += text_table(['case', 'f Hz', 'z', 'share %', 'max |df| %', 'f RMS/CRB', 'max |dz|',
                       'z RMS/CRB', 'limits', '2CRB ok', 'trials', 'FFT-HP df %', 'FFT-HP dz',
                       'log-dec dz'], lines)
    out.append('(* = under the share a target applies to; "trials" = trials meeting every '
               'target; MISS (CRB) = missed on a mode whose target is tighter than 2 x CRB)')
    for case in report['cases']:
        notes = []
        if case['refusals']:
            notes.append(f'{len(case["refusals"])} refused ({case["refusals"][0]})')
        if case['extra_modes']:
            notes.append(f'{case["extra_modes"]} extra mode(s) over the trials')
        for mode in case['modes']:
            if mode['found'] < case['trials'] - len(case['refusals']):
                notes.append(f'{mode["frequency_hz"]:.4g} Hz found in {mode["found"]}/'
                             f'{case["trials"]} trials')
        if notes:
            out.append(f'  {case["name"]}: ' + '; '.join(notes))
    mean_s = np.mean([c['seconds_per_identify'] for c in report['cases']])
    out += [f'  identify() took {1e3 * mean_s:.0f} ms per call on average over the cases.', '']
    out.append('2. Efficiency, one mode (RMS error / Cramer-Rao std; bias = mean error; '
               'boot/obs = mean bootstrap std / observed std of the estimates):')
    lines = []
    for row in report['efficiency']:
        ours = row['ours']
        lines.append([f'{row["frequency_hz"]:g} Hz z {row["damping"]:g}', f'{row["snr"]:g}',
                      str(row['trials']), _num(row['crb_frequency_hz']),
                      _num(row['crb_damping']), f'{ours["frequency_rms_over_crb"]:.2f}',
                      f'{ours["damping_rms_over_crb"]:.2f}',
                      _num(ours['frequency_bias_hz'], 2), _num(ours['damping_bias'], 2),
                      f'{row["bootstrap_over_observed"][0]:.2f}',
                      f'{row["bootstrap_over_observed"][1]:.2f}', str(len(row['refusals']))])
    out += text_table(['mode', 'peak SNR', 'trials', 'CRB f Hz', 'CRB z', 'f RMS/CRB',
                       'z RMS/CRB', 'f bias Hz', 'z bias', 'boot/obs f', 'boot/obs z',
                       'refused'], lines)
    out += ['', '3. Baselines on the same signals (bias = mean error; RMS / CRB):']
    lines = []
    for row in report['efficiency']:
        for name, label in (('ours', 'identify'), ('fft', 'FFT-HP'), ('log', 'log-dec')):
            b = row[name]
            lines.append([f'{row["frequency_hz"]:g} Hz z {row["damping"]:g}' if name == 'ours'
                          else '', f'{row["snr"]:g}' if name == 'ours' else '', label,
                          _pct(b['frequency_bias_hz'] / row['frequency_hz']),
                          _pct(b['damping_bias'] / row['damping']),
                          f'{b["frequency_rms_over_crb"]:.3g}',
                          f'{b["damping_rms_over_crb"]:.3g}', str(b['failed'])])
    out += text_table(['mode', 'SNR', 'method', 'f bias %', 'z bias % of z', 'f RMS/CRB',
                       'z RMS/CRB', 'failed'], lines)
    out.append('')
    summary = report['summary']
    by_verdict = {v: [c['name'] for c in report['cases'] if c['verdict'] == v]
                  for v in ('PASS', 'MISS (CRB)', 'FAIL')}
    out.append(f'Accuracy targets (section 1): met in {len(by_verdict["PASS"])} of '
               f'{len(report["cases"])} cases.')
    if by_verdict['MISS (CRB)']:
        out.append('  Missed where the Cramer-Rao bound itself exceeds half a limit (no unbiased '
                   'estimator meets it in every trial): ' + ', '.join(by_verdict['MISS (CRB)']))
    if by_verdict['FAIL']:
        out.append('  MISSED otherwise (the estimator falls short): '
                   + ', '.join(by_verdict['FAIL']))
    worst = max(report['efficiency'], key=_worst_ratio)
    out.append(f'Efficiency target (section 2, RMS <= {t["efficiency"]:g} x CRB, no refusal): '
               + ('met' if summary['efficiency_met'] else 'MISSED')
               + f' (worst {_worst_ratio(worst):.2f} at {worst["frequency_hz"]:g} Hz, peak SNR '
               f'{worst["snr"]:g})')
    out.append(f'Run time {report["elapsed_s"]:.1f} s.')
    return '\n'.join(out) + '\n'


def _json_ready(value: object) -> object:
    """Return the report with NaN and inf (not JSON) as None."""
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping identification-benchmark`."""
    parser.add_argument('--quick', action='store_true', help='few trials (seconds)')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """`identification-benchmark`: print the report (or its JSON); progress on stderr."""
    report = run(quick=args.quick, seed=args.seed,
                 log=lambda text: sys.stderr.write(f'identification-benchmark: {text}\n'))
    if args.json:
        json.dump(_json_ready(report), out, indent=1)
        out.write('\n')
    else:
        out.write(format_report(report))
