"""
`vibration-shaping identify`: the modes of each joint, from a recording of its free vibration.

    vibration-shaping identify INPUT [--topic T] [--joint NAME ...]
        [--signal position|acceleration] [--band FMIN:FMAX] [--max-modes N] [--from T0]
        [--json] [--write-yaml OUT] [--plot PNG]

INPUT: a rosbag2 folder (mcap or sqlite3 storage), an .mcap (or .db3) file, or a .csv file with
a header row `t,<joint>,...` (t in s, one column per joint: the values of its signal). In a
recording, TOPIC (default /flexible_axis_sim/deflection) carries sensor_msgs/JointState and a
joint's `position` is its signal (tools/recording.py: which time a sample has).

Windows. When the recording has /joint_trajectory (the setpoints), each joint's free-decay
windows are its rests after a motion (core/free_decay.py: from the first setpoint at rest to
the one the next motion leaves from); rests too short for the identification are skipped, with
a note on standard error. Otherwise (a CSV file, a recording without setpoints, a joint without
setpoints), the whole record from --from is one window. --from T0 (s after the signal's first
sample, default 0) also drops what comes earlier from the windows found from the setpoints.

Output: a table (default) or, with --json,
    {"joints": {"NAME": {"modes": [{"frequency_hz": F, "damping_ratio": Z, "share": S,
      "frequency_std_hz": ..., "damping_std": ...}], "windows": N, "snr_db": X}}}
modes sorted by frequency (core/identification.py says what each figure is; a spread that
cannot be estimated is null). --write-yaml OUT writes the parameter file fragment
`/**: ros__parameters: joints: NAME: frequencies_hz / damping_ratios` that the nodes'
--params-file takes (after the robot's own file: later files win). --plot PNG draws, per
joint, the spectrum of its strongest window with the identified modes marked, and the measured
decays with the fitted modal response over them.

Exit status: 0; 2 for bad arguments or an unreadable INPUT (one line); 1 when the
identification of a joint is refused (one line naming the joint and the reason).
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, TextIO, Tuple, Union

import numpy as np

from .arguments import UsageError
from .recording import DEFLECTION_TOPIC, read_recording, Recording, SETPOINT_TOPIC
from ..core.free_decay import free_decay_windows, rests_after_motion
from ..core.identification import (DEFAULT_BAND, DEFAULT_MAX_MODES, Identification,
                                   IdentificationError, identify, MIN_PERIODS, MIN_SAMPLES,
                                   SAMPLES_PER_PARAMETER, SIGNALS)

Window = Tuple[np.ndarray, np.ndarray]


def band(text: str) -> Tuple[float, float]:
    """Parse --band 'FMIN:FMAX' (Hz)."""
    try:
        low, high = (float(part) for part in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FMIN:FMAX in Hz, got '{text}'") from None
    if not (0.0 < low < high < math.inf):
        raise argparse.ArgumentTypeError(f'expected 0 < FMIN < FMAX < inf, got {text}')
    return low, high


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `identify`."""
    parser.add_argument('input', metavar='INPUT',
                        help='rosbag2 folder, .mcap or .db3 file, or .csv file')
    parser.add_argument('--topic', default=DEFLECTION_TOPIC,
                        help='sensor_msgs/JointState topic of the signal (default '
                             f'{DEFLECTION_TOPIC})')
    parser.add_argument('--joint', action='extend', nargs='+', default=[], metavar='NAME',
                        help='joints to identify (default: every joint of the signal)')
    parser.add_argument('--signal', choices=SIGNALS, default='position',
                        help="what the values are: 'position' (a deflection, default) or "
                             "'acceleration' (an accelerometer on the link)")
    parser.add_argument('--band', type=band, default=DEFAULT_BAND, metavar='FMIN:FMAX',
                        help='natural frequencies searched, Hz (default '
                             f'{DEFAULT_BAND[0]:g}:{DEFAULT_BAND[1]:g})')
    parser.add_argument('--max-modes', type=int, default=DEFAULT_MAX_MODES, metavar='N',
                        help=f'most modes per joint (default {DEFAULT_MAX_MODES})')
    parser.add_argument('--from', dest='start', type=float, default=0.0, metavar='T0',
                        help="s after the signal's first sample where the windows may begin "
                             '(default 0)')
    parser.add_argument('--json', action='store_true', help='JSON instead of a table')
    parser.add_argument('--write-yaml', metavar='OUT',
                        help='write the modes as a parameter file fragment for --params-file')
    parser.add_argument('--plot', metavar='PNG', help='draw the spectra and the fitted decays')


# ---------------------------------------------------------------------------------------------
# windows and identification


def _windows(recording: Recording, joint: str, start: float, band_hz: Tuple[float, float],
             max_modes: int) -> Tuple[List[Window], List[str]]:
    """Return the free-decay windows of `joint` and the notes on the rests skipped."""
    times, values = recording.signals[joint]
    first = float(times[0]) + start
    setpoints = (recording.setpoints or {}).get(joint)
    if setpoints is None:
        inside = times >= first
        return [(times[inside], values[inside])], []
    rests = rests_after_motion(setpoints.times, setpoints.positions, setpoints.velocities,
                               setpoints.accelerations)
    if not rests:
        raise RuntimeError(f'joint {joint}: no free decay to identify: its setpoints on '
                           f'{SETPOINT_TOPIC} never come to rest after a motion')
    decay = free_decay_windows(
        times, values, rests, min_duration=MIN_PERIODS / band_hz[0],
        min_samples=max(MIN_SAMPLES, SAMPLES_PER_PARAMETER * (1 + 4 * max_modes)), start=first)
    if not decay.windows:
        reasons = '; '.join(decay.skipped) or f'every rest ends before --from {start:g} s'
        raise RuntimeError(f'joint {joint}: no free-decay window long enough ({reasons}); '
                           f'raise --band FMIN to accept shorter windows')
    return list(decay.windows), list(decay.skipped)


def identify_joints(recording: Recording, joints: Sequence[str], signal: str,
                    band_hz: Tuple[float, float], max_modes: int, start: float,
                    notes: TextIO) -> Dict[str, Tuple[Identification, List[Window]]]:
    """Identify each joint; raise RuntimeError naming the first joint refused."""
    results = {}
    for joint in joints:
        windows, skipped = _windows(recording, joint, start, band_hz, max_modes)
        for reason in skipped:
            notes.write(f'vibration-shaping identify: joint {joint}: skipped {reason}\n')
        try:
            found = identify(windows, signal=signal, band=band_hz, max_modes=max_modes)
        except IdentificationError as error:
            raise RuntimeError(f'joint {joint}: {error}') from None
        for reason in found.skipped:
            notes.write(f'vibration-shaping identify: joint {joint}: left out {reason}\n')
        results[joint] = (found, [windows[i] for i in found.used])
    return results


# ---------------------------------------------------------------------------------------------
# output


def _number(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def as_json(results: Dict[str, Tuple[Identification, List[Window]]]) -> Dict[str, object]:
    """Return the --json document."""
    return {'joints': {joint: {
        'modes': [{'frequency_hz': _number(mode.frequency_hz),
                   'damping_ratio': _number(mode.damping), 'share': _number(mode.share),
                   'frequency_std_hz': _number(mode.frequency_std_hz),
                   'damping_std': _number(mode.damping_std)}
                  for mode in identification.modes],
        'windows': identification.windows, 'snr_db': _number(identification.snr_db)}
        for joint, (identification, _) in results.items()}}


def format_table(results: Dict[str, Tuple[Identification, List[Window]]]) -> str:
    """One row per mode: frequency and damping with their spread, share, windows, SNR."""
    lines = [f'{"joint":<16}{"mode":>5}{"frequency Hz":>14}{"+-std":>9}{"damping":>10}'
             f'{"+-std":>9}{"share":>7}{"windows":>9}{"SNR dB":>8}']
    for joint, (identification, _) in results.items():
        for k, mode in enumerate(identification.modes, start=1):
            lines.append(f'{joint:<16}{k:>5}{mode.frequency_hz:>14.4f}'
                         f'{mode.frequency_std_hz:>9.2g}{mode.damping:>10.4f}'
                         f'{mode.damping_std:>9.2g}{mode.share:>7.3f}'
                         f'{identification.windows:>9}{identification.snr_db:>8.1f}')
    return '\n'.join(lines)


def _double(value: float) -> float:
    """Six significant digits, kept a float (YAML writes it with a decimal point)."""
    return float(f'{value:.6g}')


def parameter_yaml(results: Dict[str, Tuple[Identification, List[Window]]],
                   source: str) -> str:
    """
    Return the --write-yaml fragment: joints.NAME.frequencies_hz, damping_ratios.

    `source` completes its first line: "# Modes identified by SOURCE."
    """
    import yaml

    joints = {joint: {'frequencies_hz': [_double(m.frequency_hz) for m in ident.modes],
                      'damping_ratios': [_double(m.damping) for m in ident.modes]}
              for joint, (ident, _) in results.items()}
    text = yaml.safe_dump({'/**': {'ros__parameters': {'joints': joints}}},
                          default_flow_style=None, sort_keys=False)
    return (f'# Modes identified by {source}.\n'
            "# Use after the robot's own parameter file: --params-file robot.yaml "
            '--params-file this.yaml\n' + text)


def write_parameter_yaml(path: Union[str, Path],
                         results: Dict[str, Tuple[Identification, List[Window]]],
                         source: str) -> None:
    """Write parameter_yaml(results, source) to `path`, creating its folder."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(parameter_yaml(results, source))


def _spectrum(window: Window, offset: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    FFT magnitude (dB, 0 at its peak) of a window resampled uniformly, less `offset`.

    No taper: a free decay tapers itself, and a window function would weigh down its start,
    where most of its energy is.
    """
    times, values = window
    count = len(times)
    uniform = np.linspace(times[0], times[-1], count)
    samples = np.interp(uniform, times, values) - offset
    size = 1 << int(math.ceil(math.log2(8 * count)))  # zero-padded: a smooth curve
    magnitude = np.abs(np.fft.rfft(samples, size))
    frequencies = np.fft.rfftfreq(size, (times[-1] - times[0]) / (count - 1))
    magnitude_db = 20.0 * np.log10(np.maximum(magnitude / max(magnitude.max(), 1e-300),
                                              1e-12))
    return frequencies, magnitude_db


def plot(results: Dict[str, Tuple[Identification, List[Window]]], band_hz: Tuple[float, float],
         signal: str, path: Path) -> None:
    """Write, per joint, the spectrum with the modes marked and the decay with its fit (PNG)."""
    from matplotlib.figure import Figure

    rows = len(results)
    figure = Figure(figsize=(12, 3.0 * rows + 0.6))
    axes = figure.subplots(rows, 2, squeeze=False, gridspec_kw={'width_ratios': [1, 1.6]})
    unit = 'deflection' if signal == 'position' else 'acceleration'
    for (joint, (identification, windows)), (left, right) in zip(results.items(), axes):
        strongest = max(range(len(windows)), key=lambda w: float(np.ptp(windows[w][1])))
        frequencies, magnitude = _spectrum(windows[strongest],
                                           identification.fits[strongest].offset)
        shown = frequencies <= 1.2 * band_hz[1]
        left.plot(frequencies[shown], magnitude[shown], color='k', lw=0.9)
        for k, mode in enumerate(identification.modes):
            left.axvline(mode.frequency_hz, color=f'C{k}', ls='--', lw=1.0,
                         label=f'{mode.frequency_hz:.3f} Hz, z = {mode.damping:.4f}')
        left.axvspan(0.0, band_hz[0], color='0.9', zorder=0)
        left.set_xlim(0.0, float(frequencies[shown][-1]))
        left.set_ylim(max(-100.0, float(magnitude[shown].min())), 5.0)
        left.set_title(f'{joint}: spectrum of its strongest decay', fontsize=9)
        left.set_xlabel('frequency (Hz); dashed: identified natural frequencies')
        left.set_ylabel('magnitude (dB)')
        left.grid(alpha=0.3)
        left.legend(fontsize=8, loc='upper right')
        for index, ((times, values), fit) in enumerate(zip(windows, identification.fits)):
            right.plot(times, values, color='0.55', lw=0.8,
                       label='measured' if index == 0 else None)
            right.plot(times, fit.response(times), color='C3', lw=0.9,
                       label='fitted modes' if index == 0 else None)
        right.set_title(f'{joint}: {identification.windows} free-decay window(s), SNR '
                        f'{identification.snr_db:.1f} dB', fontsize=9)
        right.set_xlabel("time (s since the signal's first sample)")
        right.set_ylabel(unit)
        right.grid(alpha=0.3)
        right.legend(fontsize=8, loc='upper right')
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)


# ---------------------------------------------------------------------------------------------
# the command


def run_command(args: argparse.Namespace, out: TextIO) -> None:
    """Run `identify` (see the module docstring)."""
    import sys

    if args.max_modes < 1:
        raise UsageError(f'--max-modes must be >= 1, got {args.max_modes}')
    if not (math.isfinite(args.start) and args.start >= 0.0):
        raise UsageError(f'--from must be finite and >= 0, got {args.start}')
    recording = read_recording(args.input, args.topic)
    joints = list(dict.fromkeys(args.joint)) or list(recording.signals)
    unknown = [joint for joint in joints if joint not in recording.signals]
    if unknown:
        raise UsageError(f'unknown joint(s) {", ".join(unknown)} in {args.input} (it has: '
                         f'{", ".join(recording.signals)})')
    results = identify_joints(recording, joints, args.signal, args.band, args.max_modes,
                              args.start, sys.stderr)
    if args.json:
        out.write(json.dumps(as_json(results), indent=2) + '\n')
    else:
        out.write(format_table(results) + '\n')
    if args.write_yaml:
        write_parameter_yaml(args.write_yaml, results,
                             f'`vibration-shaping identify` from {args.input} ({args.topic}, '
                             f'{args.signal})')
    if args.plot:
        plot(results, args.band, args.signal, Path(args.plot))
