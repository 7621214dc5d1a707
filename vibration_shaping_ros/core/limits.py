"""
Vibration modes and kinematic limits of one joint, validated on construction.

Units: frequencies in Hz, positions in the joint's unit (m or rad), time in s.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Tuple


def _finite_positive(name: str, value: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return number


@dataclass(frozen=True)
class Mode:
    """One lightly damped vibration mode: natural frequency (Hz) and damping ratio."""

    frequency_hz: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'frequency_hz',
                           _finite_positive('mode frequency_hz', self.frequency_hz))
        try:
            damping = float(self.damping)
        except (TypeError, ValueError):
            raise ValueError(f'mode damping must be a number, got {self.damping!r}') from None
        if not (0.0 <= damping < 1.0):
            raise ValueError(f'mode damping must satisfy 0 <= damping < 1, got {self.damping!r}')
        object.__setattr__(self, 'damping', damping)

    @property
    def omega(self) -> float:
        """Natural angular frequency w = 2 pi f (rad/s)."""
        return 2.0 * math.pi * self.frequency_hz

    @property
    def damped_omega(self) -> float:
        """Damped angular frequency wd = w sqrt(1 - z^2) (rad/s)."""
        return self.omega * math.sqrt(1.0 - self.damping ** 2)

    @property
    def decay_rate(self) -> float:
        """Envelope decay rate s = z w (1/s)."""
        return self.damping * self.omega

    @property
    def damped_period(self) -> float:
        """Damped period Td = 2 pi / wd (s)."""
        return 2.0 * math.pi / self.damped_omega

    def scaled(self, factor: float) -> 'Mode':
        """Return the same mode with its frequency multiplied by `factor` (model-error studies)."""
        return Mode(self.frequency_hz * factor, self.damping)

    @classmethod
    def parse(cls, text: str) -> 'Mode':
        """Parse 'F:Z' (Hz, damping ratio) or 'F' (undamped)."""
        parts = str(text).split(':')
        if len(parts) > 2 or not parts[0]:
            raise ValueError(f"mode must be 'FREQUENCY_HZ[:DAMPING]', got {text!r}")
        return cls(float(parts[0]), float(parts[1]) if len(parts) == 2 else 0.0)


@dataclass(frozen=True)
class JointLimits:
    """
    Kinematic limits of one joint; all magnitudes, symmetric about zero.

    `max_jerk` may be math.inf for acceleration-limited planning; velocity and acceleration
    limits must be finite. Position bounds are optional (None = unbounded).
    """

    max_velocity: float
    max_acceleration: float
    max_jerk: float
    min_position: Optional[float] = None
    max_position: Optional[float] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, 'max_velocity',
                           _finite_positive('max_velocity', self.max_velocity))
        object.__setattr__(self, 'max_acceleration',
                           _finite_positive('max_acceleration', self.max_acceleration))
        jerk = self.max_jerk
        if not (isinstance(jerk, (int, float)) and math.isinf(jerk) and jerk > 0):
            jerk = _finite_positive('max_jerk', jerk)
        object.__setattr__(self, 'max_jerk', float(jerk))
        for name in ('min_position', 'max_position'):
            bound = getattr(self, name)
            if bound is not None:
                bound = float(bound)
                if not math.isfinite(bound):
                    raise ValueError(f'{name} must be finite or absent, got {bound!r}')
                object.__setattr__(self, name, bound)
        if (self.min_position is not None and self.max_position is not None
                and self.min_position > self.max_position):
            raise ValueError(f'min_position {self.min_position} > max_position '
                             f'{self.max_position}')

    def check_position(self, position: float) -> None:
        """Raise ValueError unless `position` is finite and inside the bounds."""
        if not math.isfinite(position):
            raise ValueError(f'position must be finite, got {position!r}')
        if self.min_position is not None and position < self.min_position:
            raise ValueError(f'position {position} below min_position {self.min_position}')
        if self.max_position is not None and position > self.max_position:
            raise ValueError(f'position {position} above max_position {self.max_position}')

    def as_tuple(self) -> Tuple[float, float, float]:
        """(max_velocity, max_acceleration, max_jerk)."""
        return (self.max_velocity, self.max_acceleration, self.max_jerk)
