"""
Free-decay windows of a joint, found from its recorded setpoints.

The identification (core/identification.py) needs records of the plant vibrating freely: the
actuator at rest, so that q0'' = 0 and the deflection is a sum of damped cosines. A recording
of a run holds the setpoints the actuator followed (the trajectory_generator's
`joint_trajectory` stream: one point per message, stamped at its instant). From them:

- Between two consecutive setpoints the actuator follows their interpolation (what a
  joint_trajectory_controller and flexible_axis_sim do), so it is still over that interval
  exactly when both points hold the same position with zero velocity and acceleration (those
  they give). "Same" and "zero" are within REST_TOLERANCE of the setpoints' own scale (their
  position range, peak velocity and peak acceleration): exact holds, as the generator
  publishes, and the rounding of other sources count as rest.
- A rest is a run of still intervals. It is a free-decay window when a motion came before it.
  It starts at the first setpoint of the run: from that instant on the actuator no longer
  moves, so the decay is free from its very first sample (no settling margin: a margin would
  only throw away the strongest, most informative part of the decay). It ends at the last
  setpoint of the run, from which the next motion leaves; a rest that lasts to the end of the
  recorded setpoints lasts to the end of the signal (the actuator holds its last setpoint).
- A real servo lags its setpoint: its own settling then belongs to the window. The model of the
  identification has damped cosines and a constant only, so a slow servo transient shows up as a
  poorly fitted start; give such a record a later start (`start`) or identify from a sensor
  that excludes the servo.

Windows too short for the identification (fewer than `min_samples` samples, or shorter than
`min_duration` seconds) are skipped with a reason. Times are in seconds on one axis for the
signal and the setpoints; positions in the joint's unit.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

REST_TOLERANCE = 1e-9
"""Relative tolerance of rest: of the position range, the peak velocity, the peak acceleration."""


@dataclass(frozen=True)
class FreeDecay:
    """
    The free-decay windows of one joint's signal.

    `windows` holds (times, values) of each usable window, `intervals` its (start, end) in s,
    `skipped` one reason per rest that was too short (empty when none was).
    """

    windows: Tuple[Tuple[np.ndarray, np.ndarray], ...]
    intervals: Tuple[Tuple[float, float], ...]
    skipped: Tuple[str, ...]


def _scale(values: np.ndarray) -> float:
    return REST_TOLERANCE * float(np.max(np.abs(values))) if values.size else 0.0


def rests_after_motion(times: ArrayLike, positions: ArrayLike,
                       velocities: Optional[ArrayLike] = None,
                       accelerations: Optional[ArrayLike] = None) -> List[Tuple[float, float]]:
    """
    Return (start, end) of every rest of the setpoints that follows a motion (s).

    `times` strictly increasing; `velocities`, `accelerations` optional (None or empty: the
    setpoints do not give them). A rest still going on at the last setpoint ends at +inf.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    p = np.asarray(positions, dtype=float).reshape(-1)
    if len(t) != len(p):
        raise ValueError(f'{len(t)} setpoint times but {len(p)} positions')
    if len(t) < 2:
        return []
    if np.any(np.diff(t) <= 0.0):
        raise ValueError('setpoint times must be strictly increasing')
    still = np.abs(np.diff(p)) <= REST_TOLERANCE * float(np.ptp(p))
    for derivative in (velocities, accelerations):
        if derivative is None:
            continue
        values = np.asarray(derivative, dtype=float).reshape(-1)
        if values.size == 0:
            continue
        if len(values) != len(t):
            raise ValueError(f'{len(t)} setpoint times but {len(values)} derivatives')
        quiet = np.abs(values) <= _scale(values)
        still &= quiet[:-1] & quiet[1:]
    # interval k runs from t[k] to t[k + 1]; a rest is a run of still intervals
    change = np.diff(still.astype(np.int8))
    starts = list(np.flatnonzero(change == 1) + 1)   # still begins after a moving interval
    ends = list(np.flatnonzero(change == -1) + 1)    # moving begins at setpoint index
    rests = []
    for first in starts:
        later = [end for end in ends if end > first]
        rests.append((float(t[first]), float(t[later[0]]) if later else math.inf))
    return rests


def free_decay_windows(times: ArrayLike, values: ArrayLike,
                       rests: List[Tuple[float, float]], *, min_duration: float,
                       min_samples: int, start: float = -math.inf) -> FreeDecay:
    """
    Cut the signal (times, values) into the free-decay windows `rests` (rests_after_motion).

    A window holds the samples with rest start <= t <= rest end, and none before `start` (s).
    Windows with fewer than `min_samples` samples or shorter than `min_duration` s are
    skipped, with a reason naming their interval.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    y = np.asarray(values, dtype=float).reshape(-1)
    windows, intervals, skipped = [], [], []
    for rest_start, rest_end in rests:
        first, last = max(rest_start, start), rest_end
        if last <= first:
            continue
        inside = (t >= first) & (t <= last)
        count = int(np.count_nonzero(inside))
        end = float(t[inside][-1]) if count else first
        text = f'the rest from {first:.3f} s to {min(last, end):.3f} s'
        duration = end - first
        if count < min_samples:
            skipped.append(f'{text} holds {count} samples, fewer than {min_samples}')
        elif duration < min_duration:
            skipped.append(f'{text} lasts {duration:.3g} s, shorter than {min_duration:.3g} s')
        else:
            windows.append((t[inside], y[inside]))
            intervals.append((float(t[inside][0]), end))
    return FreeDecay(tuple(windows), tuple(intervals), tuple(skipped))
