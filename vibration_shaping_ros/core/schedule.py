"""
Modes whose frequency (and optionally damping) depends on a scheduling position.

The inertia an axis drives depends on the pose: a robot joint's mode moves with the other
joints, a crane's pendulum with the rope length, a gantry's mode with the carriage. With s the
scheduling position (the joint's own actuator position, or another joint's), each mode obeys

    e'' + 2 z(s) w(s) e' + w(s)^2 e = -q0''        w(s) = 2 pi f(s)

A `FrequencySchedule` is a piecewise-linear table in s: at each table position a frequency
factor per mode (one column: the same factor for every mode of the joint) and, optionally, the
damping ratio of each mode. The mode's frequency at s is its base frequency (the joint's
`Mode.frequency_hz`) times the interpolated factor; beyond the end points the values are
clamped. The table keeps the modes in their order of frequency at every position (the state
layout of the simulator and the design of multi-mode shapers rely on it).

Units: positions in the scheduling joint's unit (m or rad), frequencies in Hz.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from .limits import Mode


def _matrix(name: str, values: object, rows: int) -> np.ndarray:
    """Return `values` as a finite (rows, k) float array: a flat list is one column."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be numbers, got {values!r}') from None
    if array.ndim <= 1:
        array = array.reshape(-1, 1)
    if array.ndim != 2 or array.shape[0] != rows or array.shape[1] == 0:
        raise ValueError(f'{name} needs one row per table position ({rows}), got shape '
                         f'{array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {values!r}')
    return array


@dataclass(frozen=True, eq=False)
class FrequencySchedule:
    """
    Piecewise-linear frequency factors (and dampings) of a joint's modes in a position.

    `positions` (P,) strictly increasing (the scheduling joint's unit); `factors` (P, K),
    K = 1 (one factor for every mode) or K = the number of modes, each > 0; `dampings`
    (P, K) damping ratios in [0, 1), or None (every mode keeps its own damping); `joint` the
    name of the scheduling joint, None for the joint's own actuator position. Clamped beyond
    the end points. The arrays are read-only copies; raises ValueError on bad data.
    """

    positions: np.ndarray
    factors: np.ndarray
    dampings: Optional[np.ndarray] = None
    joint: Optional[str] = None

    def __post_init__(self) -> None:
        try:
            positions = np.array(self.positions, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f'schedule positions must be numbers, got '
                             f'{self.positions!r}') from None
        if positions.size == 0 or not np.all(np.isfinite(positions)):
            raise ValueError(f'schedule positions must be finite and not empty, got '
                             f'{self.positions!r}')
        if np.any(np.diff(positions) <= 0.0):
            raise ValueError(f'schedule positions must increase strictly, got '
                             f'{positions.tolist()}')
        factors = _matrix('schedule factors', self.factors, positions.size)
        if np.any(factors <= 0.0):
            raise ValueError(f'schedule factors must be > 0, got {factors.tolist()}')
        dampings = self.dampings
        if dampings is not None:
            dampings = _matrix('schedule dampings', dampings, positions.size)
            if np.any(dampings < 0.0) or np.any(dampings >= 1.0):
                raise ValueError(f'schedule dampings must satisfy 0 <= z < 1, got '
                                 f'{dampings.tolist()}')
            dampings.setflags(write=False)
        if self.joint is not None and not (isinstance(self.joint, str) and self.joint):
            raise ValueError(f'schedule joint must be a non-empty name or None, got '
                             f'{self.joint!r}')
        positions.setflags(write=False)
        factors.setflags(write=False)
        object.__setattr__(self, 'positions', positions)
        object.__setattr__(self, 'factors', factors)
        object.__setattr__(self, 'dampings', dampings)

    # ------------------------------------------------------------------ construction
    @classmethod
    def constant(cls, factor: float = 1.0) -> 'FrequencySchedule':
        """Return the schedule of one factor everywhere (1: the modes as given)."""
        return cls(np.zeros(1), np.full((1, 1), float(factor)))

    @classmethod
    def parse(cls, text: str, joint: Optional[str] = None) -> 'FrequencySchedule':
        """
        Parse 'Q:S[,Q:S...]': at position Q the factor S on every mode (CLI --frequency-scale).

        Positions must increase; one pair is a constant factor. Raises ValueError.
        """
        pairs = [item.strip() for item in str(text).split(',')]
        positions, factors = [], []
        for item in pairs:
            parts = item.split(':')
            if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
                raise ValueError(f"frequency scale must be 'POSITION:FACTOR[,POSITION:FACTOR"
                                 f"...]', got {text!r}")
            try:
                positions.append(float(parts[0]))
                factors.append(float(parts[1]))
            except ValueError:
                raise ValueError(f'frequency scale {item!r} is not two numbers') from None
        return cls(np.array(positions), np.array(factors), joint=joint)

    @classmethod
    def from_frequencies(cls, positions: ArrayLike, frequencies_hz: ArrayLike,
                         modes: Sequence[Mode], dampings: Optional[ArrayLike] = None,
                         joint: Optional[str] = None) -> 'FrequencySchedule':
        """
        Build from per-mode frequencies (Hz) at each position, (P, K) or flat row-major.

        Row-major: the K modes' frequencies at the first position, then at the second, ...
        (the layout of a flat ROS double array). The factors are relative to `modes`.
        """
        modes = tuple(modes)
        positions = np.array(positions, dtype=float).reshape(-1)
        count = len(modes)
        flat = np.array(frequencies_hz, dtype=float).reshape(-1)
        if count == 0 or flat.size != positions.size * count:
            raise ValueError(f'schedule frequencies need {positions.size} x {count} values '
                             f'(positions x modes), got {flat.size}')
        base = np.array([mode.frequency_hz for mode in modes])
        zetas = None
        if dampings is not None:
            zetas = np.array(dampings, dtype=float).reshape(-1)
            if zetas.size != flat.size:
                raise ValueError(f'schedule dampings need {flat.size} values, got {zetas.size}')
            zetas = zetas.reshape(positions.size, count)
        return cls(positions, flat.reshape(positions.size, count) / base, zetas, joint)

    # ------------------------------------------------------------------ properties
    @property
    def columns(self) -> int:
        """Return K: 1 (one factor for every mode) or the number of modes."""
        return int(self.factors.shape[1])

    @property
    def is_constant(self) -> bool:
        """Return True when the factors (and dampings) are the same at every position."""
        same = bool(np.all(self.factors == self.factors[:1]))
        if self.dampings is not None:
            same = same and bool(np.all(self.dampings == self.dampings[:1]))
        return same

    def check(self, modes: Sequence[Mode]) -> None:
        """Raise ValueError unless the table fits `modes` and keeps their order everywhere."""
        modes = tuple(modes)
        if not modes:
            raise ValueError('a frequency schedule needs at least one mode')
        if self.columns not in (1, len(modes)):
            raise ValueError(f'the schedule has {self.columns} columns for {len(modes)} modes '
                             '(give 1 or one per mode)')
        if self.dampings is not None and self.dampings.shape[1] not in (1, len(modes)):
            raise ValueError('the schedule dampings need 1 column or one per mode')
        base = np.array([mode.frequency_hz for mode in modes])
        if np.any(np.diff(base) < 0.0):
            raise ValueError('modes must be given in increasing order of frequency')
        if self.columns > 1 and np.any(np.diff(self.factors * base, axis=1) < 0.0):
            raise ValueError('the schedule must keep the modes in increasing order of '
                             'frequency at every position')

    # ------------------------------------------------------------------ evaluation
    def factor_at(self, position: ArrayLike) -> np.ndarray:
        """Factors at `position` (scalar or array): shape position.shape + (K,), clamped."""
        position = np.asarray(position, dtype=float)
        return np.stack([np.interp(position, self.positions, column)
                         for column in self.factors.T], axis=-1)

    def damping_at(self, position: ArrayLike) -> Optional[np.ndarray]:
        """Damping ratios at `position` (like factor_at), or None where modes keep theirs."""
        if self.dampings is None:
            return None
        position = np.asarray(position, dtype=float)
        return np.stack([np.interp(position, self.positions, column)
                         for column in self.dampings.T], axis=-1)

    def modes_at(self, modes: Sequence[Mode], position: float) -> Tuple[Mode, ...]:
        """Return `modes` with the frequencies (and dampings) of the schedule at `position`."""
        modes = tuple(modes)
        factors = np.broadcast_to(self.factor_at(float(position)), (len(modes),))
        dampings = self.damping_at(float(position))
        if dampings is not None:
            dampings = np.broadcast_to(dampings, (len(modes),))
        return tuple(Mode(mode.frequency_hz * float(factor),
                          mode.damping if dampings is None else float(dampings[k]))
                     for k, (mode, factor) in enumerate(zip(modes, factors)))

    def factor_range(self, low: float, high: float) -> Tuple[np.ndarray, np.ndarray]:
        """Smallest and largest factor (K,) over the positions [low, high] (either order)."""
        low, high = min(low, high), max(low, high)
        inside = self.positions[(self.positions > low) & (self.positions < high)]
        values = self.factor_at(np.concatenate([[low, high], inside]))
        return values.min(axis=0), values.max(axis=0)

    def describe(self) -> str:
        """One line: the table (position: factors) and the scheduling joint."""
        points = ', '.join(
            f'{position:g}: ' + '/'.join(f'{factor:g}' for factor in row)
            for position, row in zip(self.positions, self.factors))
        source = f'joint {self.joint}' if self.joint else 'own position'
        return f'frequency x [{points}] in the {source}'
