"""
Figures of the founding paper (Béarée 2014, figures 3 to 8), recomputed with the library.

Every curve comes from the package itself: profiles planned by `MotionPlanner`, spectra as the
numerical Fourier transform of their acceleration (with the paper's closed forms, THEORY.md
section 2, drawn dashed on top), filters from `core.iir_filters`, shapers and smoothing
filters from the core, residuals and deflections from the exact flexible-axis simulation.
PNG files, drawn headless with matplotlib's Agg renderer (no pyplot, no display needed).

| name          | content                                                              |
|---------------|----------------------------------------------------------------------|
| fig3          | cubic and quintic: time response and |Q''(Omega)|                     |
| fig4          | acceleration-limited for several alpha                               |
| fig5          | jerk-limited for several beta (alpha = 1/4)                          |
| fig6          | notch, inverse-model and ZV filters: frequency and step responses    |
| fig8          | residual vs damping: jerk-limited and damped-jerk (E convention)     |
| sensitivity   | residual V(f/f0) of every shaper and of the smoothing filters        |
| deflection    | one realistic move: deflection of ruckig against the shaped methods  |
| scheduled     | a mode falling 40 % over the move: fixed ZVD against edge-wise shaping |
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import math
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, TextIO, Tuple

from matplotlib.figure import Figure
import numpy as np

from .arguments import names
from ..core.auto import AutoPlanner
from ..core.flexible_axis import FlexibleAxis
from ..core.iir_filters import InverseModelFilter, NotchFilter
from ..core.limits import JointLimits, Mode
from ..core.methods import MotionPlanner
from ..core.metrics import residual_percent, settle_time, simulate_motion
from ..core.schedule import FrequencySchedule
from ..core.scheduled_auto import ScheduledAutoPlanner
from ..core.scheduled_axis import ScheduledAxis
from ..core.scheduled_planning import ScheduledPlanner
from ..core.shapers import SHAPERS, zv
from ..core.smoothing import SmoothingFilter

_OMEGA = np.linspace(1e-3, 8.0, 800)     # dimensionless frequency Omega = f T
_TIME_SAMPLES = 4001
_DPI = 100


# ------------------------------------------------------------------ closed forms (THEORY 2)
def _cubic_spectrum(omega: np.ndarray) -> np.ndarray:
    x = np.pi * omega
    return 6.0 / (np.pi ** 2 * omega ** 2) * np.abs(np.sin(x) - x * np.cos(x))


def _quintic_spectrum(omega: np.ndarray) -> np.ndarray:
    x = np.pi * omega
    return (30.0 / (np.pi ** 4 * omega ** 4)
            * np.abs((3.0 - x ** 2) * np.sin(x) - 3.0 * x * np.cos(x)))


def _acceleration_limited_spectrum(omega: np.ndarray, alpha: float) -> np.ndarray:
    x = np.pi * omega
    return 2.0 / ((1.0 - alpha) * alpha * x) * np.abs(np.sin((1.0 - alpha) * x)
                                                      * np.sin(alpha * x))


def _jerk_limited_spectrum(omega: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    x = np.pi * omega
    scale = 2.0 / ((1.0 - alpha) * (1.0 - beta) * beta * alpha ** 2 * x ** 2)
    return scale * np.abs(np.sin((1.0 - alpha) * x) * np.sin(alpha * (1.0 - beta) * x)
                          * np.sin(alpha * beta * x))


# ------------------------------------------------------------------ helpers
def _spectrum(motion, omega: np.ndarray) -> np.ndarray:
    """|integral a(t) e^{-j 2 pi Omega t / T} dt| of a move of T = 1 s (trapezoid rule)."""
    times = np.union1d(np.linspace(motion.start_time, motion.end_time, _TIME_SAMPLES),
                       motion.event_times())
    times = times[(times >= motion.start_time) & (times <= motion.end_time)]
    # One-sided values just inside both ends of every interval (the acceleration may jump).
    left = motion.evaluate(np.maximum(times[1:] - 1e-12, times[:-1]))[2]
    right = motion.evaluate(np.minimum(times[:-1] + 1e-12, times[1:]))[2]
    result = np.empty(len(omega))
    widths = 0.5 * np.diff(times)
    for first in range(0, len(omega), 64):
        phase = np.exp(-2j * np.pi * np.outer(omega[first:first + 64], times))
        result[first:first + 64] = np.abs(phase[:, :-1] @ (right * widths)
                                          + phase[:, 1:] @ (left * widths))
    return result


def _new_figure(rows: int, columns: int, title: str,
                size: Tuple[float, float] = (11.0, 7.0)) -> Tuple[Figure, np.ndarray]:
    figure = Figure(figsize=size, dpi=_DPI, layout='constrained')
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).reshape(rows, columns)
    figure.suptitle(title)
    return figure, axes


def _profile_figure(title: str, motions: Sequence[Tuple[str, object, np.ndarray]]) -> Figure:
    """Position, velocity, acceleration over t/T and |Q''(Omega)| (numeric and closed form)."""
    figure, axes = _new_figure(2, 2, title)
    for index, (label, motion, closed) in enumerate(motions):
        color = f'C{index}'
        times = np.linspace(motion.start_time, motion.end_time, 1001)
        states = motion.evaluate(times)
        for axis, row in zip((axes[0, 0], axes[0, 1], axes[1, 0]), states[:3]):
            axis.plot(times, row, color=color, label=label)
        axes[1, 1].plot(_OMEGA, _spectrum(motion, _OMEGA), color=color, label=label)
        axes[1, 1].plot(_OMEGA, closed, color='k', linestyle=':', linewidth=1.0)
    for axis, name, unit in ((axes[0, 0], 'position q', 'm'),
                             (axes[0, 1], "velocity q'", 'm/s'),
                             (axes[1, 0], "acceleration q''", 'm/s$^2$')):
        axis.set_xlabel('time t (s), move of P = 1 m in T = 1 s')
        axis.set_ylabel(f'{name} ({unit})')
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize='small')
    spectrum = axes[1, 1]
    spectrum.plot([], [], color='k', linestyle=':', label='closed form (paper)')
    spectrum.set_xlabel(r'dimensionless frequency $\Omega = f\,T$')
    spectrum.set_ylabel('$|\\ddot Q(\\Omega)|$ (m/s)')
    spectrum.set_yscale('log')
    spectrum.set_ylim(1e-3, 10.0)
    spectrum.grid(True, which='both', alpha=0.3)
    spectrum.legend(fontsize='small')
    return figure


# ------------------------------------------------------------------ figures 3 to 5
def figure_3() -> Figure:
    """Cubic and quintic moves of P = 1 m in T = 1 s (limits chosen to give exactly T = 1)."""
    cubic = MotionPlanner('cubic', JointLimits(1.5, 6.0, math.inf)).plan(0.0, 1.0)
    quintic = MotionPlanner('quintic', JointLimits(15.0 / 8.0, 10.0 / math.sqrt(3.0),
                                                   60.0)).plan(0.0, 1.0)
    return _profile_figure('Fig. 3: polynomial laws of degree 3 and 5 (P = 1 m, T = 1 s)',
                           [('cubic (eq. 6-9)', cubic, _cubic_spectrum(_OMEGA)),
                            ('quintic (eq. 10-11)', quintic, _quintic_spectrum(_OMEGA))])


def figure_4(alphas: Sequence[float] = (0.1, 0.25, 0.5)) -> Figure:
    """Acceleration-limited moves with Ta = alpha T: Amax = P / (alpha (1 - alpha) T^2)."""
    motions = []
    for alpha in alphas:
        limits = JointLimits(1.0 / (1.0 - alpha), 1.0 / (alpha * (1.0 - alpha)), math.inf)
        motion = MotionPlanner('trapezoid', limits).plan(0.0, 1.0)
        motions.append((f'alpha = {alpha:g}', motion,
                        _acceleration_limited_spectrum(_OMEGA, alpha)))
    return _profile_figure('Fig. 4: acceleration-limited law for several alpha '
                           '(P = 1 m, T = 1 s, eq. 12-15)', motions)


def figure_5(betas: Sequence[float] = (0.1, 0.25, 0.5), alpha: float = 0.25) -> Figure:
    """Jerk-limited moves, Ta = alpha T, Tj = beta Ta (boxes (1-alpha)T, alpha(1-beta)T, Tj)."""
    motions = []
    for beta in betas:
        velocity = 1.0 / (1.0 - alpha)
        second, third = alpha * (1.0 - beta), alpha * beta      # box lengths (s), T = 1
        limits = JointLimits(velocity, velocity / max(second, third),
                             velocity / (second * third))
        motion = MotionPlanner('ruckig', limits).plan(0.0, 1.0)
        motions.append((f'beta = {beta:g}', motion, _jerk_limited_spectrum(_OMEGA, alpha, beta)))
    return _profile_figure(f'Fig. 5: jerk-limited law for several beta (alpha = {alpha:g}, '
                           'P = 1 m, T = 1 s, eq. 16-17)', motions)


# ------------------------------------------------------------------ figure 6
def figure_6(mode: Mode = Mode(1.0, 0.05), q: float = 1.0) -> Figure:
    """Notch (eq. 19), inverse model (eq. 18) and ZV (eq. 20-22) tuned to one mode."""
    notch = NotchFilter(mode, q)
    fast = 1.0 / (5.0 * mode.omega)
    inverse = InverseModelFilter(mode, fast, fast)
    shaper = zv(mode)
    figure, axes = _new_figure(1, 2, f'Fig. 6: generic vibration filters tuned to one mode '
                                     f'(f0 = {mode.frequency_hz:g} Hz, zeta = {mode.damping:g})',
                               size=(11.0, 4.5))
    ratio = np.linspace(0.0, 5.0, 1001)
    frequencies = ratio * mode.frequency_hz
    left, right = axes[0]
    left.plot(ratio, np.abs(notch.transfer(frequencies)), label=f'notch, Q = {q:g}')
    left.plot(ratio, np.abs(inverse.transfer(frequencies)),
              label=f'inverse model, ta = tb = {fast * 1e3:.0f} ms')
    left.plot(ratio, shaper.residual_vibration(frequencies, 0.0), label='ZV shaper')
    left.set_xlabel('frequency ratio f / f0')
    left.set_ylabel('gain |F(j 2 pi f)|')
    left.set_yscale('log')
    left.set_ylim(1e-3, 50.0)
    left.grid(True, which='both', alpha=0.3)
    left.legend(fontsize='small')
    times = np.linspace(-0.1, 3.0, 1001) * mode.damped_period
    right.plot(times, notch.step_response(times), label=f'notch, Q = {q:g}')
    right.plot(times, inverse.step_response(times), label='inverse model')
    right.plot(times, np.where(times >= 0.0, shaper.amplitudes[0], 0.0)
               + np.where(times >= shaper.times[1], shaper.amplitudes[1], 0.0),
               label='ZV shaper')
    right.set_ylim(-0.5, 3.0)
    right.set_xlabel('time t (s)')
    right.set_ylabel('step response (m, unit step)')
    right.grid(True, alpha=0.3)
    right.legend(fontsize='small', title='inverse model starts at '
                 f'{inverse.step_response(np.array([0.0]))[0]:.0f}')
    return figure


# ------------------------------------------------------------------ figure 8
def figure_8(dampings: Sequence[float] = tuple(np.linspace(0.0, 0.3, 16))) -> Figure:
    """Residual (E convention, % of the acceleration-limited move) against the damping."""
    limits = JointLimits(1.0, 10.0, math.inf)
    results: Dict[str, List[float]] = {'jerk_limited': [], 'damped_jerk': []}
    for damping in dampings:
        mode = Mode(1.0, float(damping))
        axis = FlexibleAxis.from_modes([mode])
        reference = MotionPlanner('trapezoid', limits, (mode,)).plan(0.0, 1.0)
        for profile in results:
            motion = MotionPlanner(profile, limits, (mode,), periods=1).plan(0.0, 1.0)
            results[profile].append(residual_percent(axis, motion, reference, 'E'))
    figure, axes = _new_figure(1, 1, 'Fig. 8: residual vibration against the damping of the '
                                     'mode (Tj = Td, one mode at 1 Hz)', size=(8.0, 5.0))
    axis = axes[0, 0]
    axis.plot(dampings, results['jerk_limited'], marker='o', label='jerk-limited (box of Td)')
    axis.plot(dampings, results['damped_jerk'], marker='s',
              label='damped-jerk (truncated exponential of Td)')
    reference_z = [0.05, 0.1, 0.2, 0.3]
    axis.plot(reference_z, [4.29, 7.41, 11.27, 13.08], linestyle='none', marker='x',
              color='k', label='THEORY.md reference values')
    axis.set_xlabel('damping ratio zeta')
    axis.set_ylabel('residual vibration (% of acceleration-limited, E convention)')
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize='small')
    return figure


# ------------------------------------------------------------------ sensitivity curves
def _filter_residual(smoothing: SmoothingFilter, modes: Sequence[Mode]) -> np.ndarray:
    """V of a smoothing filter on damped plants, exact: E residual of a filtered short move."""
    reference = MotionPlanner('trapezoid', JointLimits(1.0, 10.0, math.inf)).plan(0.0, 0.05)
    filtered = replace(reference, smoothing=smoothing)
    return np.array([residual_percent(FlexibleAxis.from_modes([mode]), filtered, reference,
                                      'E') / 100.0 for mode in modes])


def figure_sensitivity(design: Mode = Mode(1.0, 0.1), vtol: float = 0.05) -> Figure:
    """V(f/f0) of every shaper and of the jerk-limited / damped-jerk filters."""
    figure, axes = _new_figure(1, 2, 'Residual vibration V against the frequency error '
                                     f'(design f0 = {design.frequency_hz:g} Hz, Vtol = '
                                     f'{100 * vtol:g} % for the EI family)', size=(12.0, 5.0))
    ratio = np.linspace(0.2, 2.5, 461)
    undamped = Mode(design.frequency_hz, 0.0)
    left, right = axes[0]
    for name, factory in SHAPERS.items():
        left.plot(ratio, factory(undamped, vtol).residual_vibration(ratio * undamped.frequency_hz,
                                                                    0.0), label=name)
    box = SmoothingFilter.for_mode(undamped, 1, damped=False)
    left.plot(ratio, np.abs(box.transfer(ratio * undamped.frequency_hz)), color='k',
              label='jerk-limited, Tj = Td (|F|)')
    mistuned = SmoothingFilter.for_mode(design, 1, damped=True)
    left.plot(ratio, np.abs(mistuned.transfer(ratio * undamped.frequency_hz)), color='k',
              linestyle='--', label=f'damped-jerk for zeta = {design.damping:g} (|F|)')
    left.set_title('undamped plant and designs (V = |F(j 2 pi f)|)', fontsize='medium')
    coarse = np.linspace(0.2, 2.5, 47)
    for name, factory in SHAPERS.items():
        right.plot(ratio, factory(design, vtol).residual_vibration(ratio * design.frequency_hz,
                                                                   design.damping), label=name)
    plants = [Mode(design.frequency_hz * r, design.damping) for r in coarse]
    for damped, style, label in ((False, '-', 'jerk-limited, Tj = Td'),
                                 (True, '--', 'damped-jerk, Tj = Td')):
        smoothing = SmoothingFilter.for_mode(design, 1, damped=damped)
        right.plot(coarse, _filter_residual(smoothing, plants), color='k', linestyle=style,
                   marker='.', label=label)
    right.set_title(f'plant and designs with zeta = {design.damping:g}', fontsize='medium')
    for axis in (left, right):
        axis.set_xlabel('frequency ratio f / f0 (plant over design)')
        axis.set_ylabel('residual vibration V (fraction of unshaped)')
        axis.set_yscale('log')
        axis.set_ylim(1e-4, 1.5)
        axis.axhline(vtol, color='grey', linewidth=0.8)
        axis.grid(True, which='both', alpha=0.3)
        axis.legend(fontsize='x-small', ncol=2)
    return figure


# ------------------------------------------------------------------ one realistic move
def _deflections(axis, curves: Sequence[Tuple[str, object, object]], horizon: float,
                 tolerance: float) -> None:
    """Plot each (label, motion, plant)'s deflection up to `horizon` (s), its settle time."""
    for index, (label, motion, plant) in enumerate(curves):
        response = simulate_motion(plant, motion, t_after=horizon - motion.end_time)
        settle = settle_time(plant, motion, tolerance)
        axis.plot(response.times, 1e3 * response.deflection, color=f'C{index}',
                  label=f'{label}: settles at {settle:.3f} s')
        if settle <= horizon:
            axis.axvline(settle, color=f'C{index}', linewidth=0.8, linestyle=':')
    axis.axhspan(-1e3 * tolerance, 1e3 * tolerance, color='grey', alpha=0.3,
                 label=f'tolerance +-{1e3 * tolerance:g} mrad')
    axis.set_yscale('symlog', linthresh=1e3 * tolerance)
    axis.set_ylabel('deflection e (mrad, linear within the tolerance)')


def figure_deflection(mode: Mode = Mode(3.2, 0.04),
                      limits: JointLimits = JointLimits(1.5, 4.0, 40.0),
                      distance: float = 1.0, tolerance: float = 1e-4,
                      error: float = 0.1) -> Figure:
    """Deflection of one move (small arm, shoulder_pan) for ruckig and the shaped methods."""
    planners: List[Tuple[str, Callable[[], object]]] = [
        (method, lambda method=method: MotionPlanner.from_method(method, limits, (mode,))
         .plan(0.0, distance))
        for method in ('ruckig', 'ruckig+zv', 'ruckig+zvd', 'damped_jerk')]
    planners.append(('auto', lambda: AutoPlanner(limits, (mode,), tolerance)
                     .plan(0.0, distance)))
    planners.append((f'auto +-{100 * error:g} %', lambda: AutoPlanner(
        limits, (mode,), tolerance, error).plan(0.0, distance)))
    motions = [(label, build()) for label, build in planners]
    figure, axes = _new_figure(2, 1, f'Deflection for one move of {distance:g} rad (joint '
                                     f'shoulder_pan: {mode.frequency_hz:g} Hz, zeta '
                                     f'{mode.damping:g}; v {limits.max_velocity:g}, a '
                                     f'{limits.max_acceleration:g}, j {limits.max_jerk:g})',
                               size=(11.0, 7.5))
    horizon = 2.5
    for row, factor in enumerate((1.0, 1.0 - error)):
        axis = axes[row, 0]
        plant = FlexibleAxis.from_modes([mode.scaled(factor)])
        _deflections(axis, [(label, motion, plant) for label, motion in motions], horizon,
                     tolerance)
        axis.set_xlim(0.0, horizon)
        axis.set_xlabel('time t (s)')
        plant_text = 'plant = model' if factor == 1.0 else \
            f'plant frequency {100 * (factor - 1):+g} % off the model'
        axis.set_title(plant_text, fontsize='medium')
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize='x-small', ncol=2, loc='upper right')
    return figure


def figure_scheduled(mode: Mode = Mode(2.5, 0.02),
                     limits: JointLimits = JointLimits(1.2, 3.0, 30.0),
                     distance: float = 1.5, fall: float = 0.4,
                     tolerance: float = 1e-4) -> Figure:
    """One move whose mode falls `fall` over it: the fixed ZVDs against edge-wise shaping."""
    schedule = FrequencySchedule([0.0, distance], [1.0, 1.0 - fall])
    plant = ScheduledAxis((mode,), schedule)
    motions = [(method, ScheduledPlanner(method, limits, (mode,), schedule).plan(0.0, distance))
               for method in ('ruckig+zvd@start', 'ruckig+zvd@end', 'ruckig+2hump_ei@range',
                              'ruckig+zv@edges')]
    motions.append(('auto', ScheduledAutoPlanner(limits, (mode,), schedule, tolerance)
                    .plan(0.0, distance)))
    figure, axes = _new_figure(2, 1, f'A mode falling {100 * fall:g} % over the move: '
                                     f'{mode.frequency_hz:g} Hz at 0, '
                                     f'{mode.frequency_hz * (1 - fall):g} Hz at {distance:g} '
                                     f'rad (zeta {mode.damping:g}; v {limits.max_velocity:g},'
                                     f' a {limits.max_acceleration:g}, j {limits.max_jerk:g})',
                               size=(11.0, 7.5))
    horizon = 6.0
    top, bottom = axes[0, 0], axes[1, 0]
    _deflections(top, [(label, motion, plant.along(motion.goal)) for label, motion in motions],
                 horizon, tolerance)
    times = np.linspace(0.0, horizon, 1201)
    for index, (label, motion) in enumerate(motions):
        positions = motion.evaluate(times)[0]
        bottom.plot(times, mode.frequency_hz * schedule.factor_at(positions)[:, 0],
                    color=f'C{index}', label=label)
    top.set_title('time-varying plant (the frequency follows the actuator position)',
                  fontsize='medium')
    top.legend(fontsize='x-small', ncol=2, loc='upper right')
    bottom.set_ylabel('mode frequency along the move (Hz)')
    bottom.legend(fontsize='x-small', loc='upper right')
    for axis in (top, bottom):
        axis.set_xlim(0.0, horizon)
        axis.set_xlabel('time t (s)')
        axis.grid(True, alpha=0.3)
    return figure


FIGURES: Dict[str, Callable[[], Figure]] = {
    'fig3': figure_3, 'fig4': figure_4, 'fig5': figure_5, 'fig6': figure_6,
    'fig8': figure_8, 'sensitivity': figure_sensitivity, 'deflection': figure_deflection,
    'scheduled': figure_scheduled,
}
"""Figure names (file stems) and the functions that draw them."""


def write_figures(directory: str, names: Optional[Sequence[str]] = None) -> List[Path]:
    """Draw the figures `names` (default all) as PNG files in `directory`; return the paths."""
    names = list(FIGURES) if not names else list(names)
    unknown = [name for name in names if name not in FIGURES]
    if unknown:
        raise ValueError(f'unknown figure {unknown[0]!r}; choose from {", ".join(FIGURES)}')
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        path = folder / f'{name}.png'
        FIGURES[name]().savefig(path)
        paths.append(path)
    return paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `vibration-shaping figures`."""
    parser.add_argument('--out', required=True, metavar='DIR', help='output directory')
    parser.add_argument('--only', metavar='NAMES',
                        help='comma-separated figure names (default: all)')


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """`figures`: write the PNG files and print their paths."""
    for path in write_figures(args.out, names(args.only)):
        out.write(f'{path}\n')
