"""What the `vibration-shaping` commands share: one-line usage errors and option types."""
from __future__ import annotations

import argparse
import math
from typing import List, Optional

from ..core.limits import Mode
from ..core.schedule import FrequencySchedule


class UsageError(Exception):
    """A bad command line: reported in one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError instead of printing the usage."""

    def error(self, message: str) -> None:  # argparse's hook; one line instead of usage
        raise UsageError(message)


def mode(text: str) -> Mode:
    """Parse a --mode option 'F:Z' (Hz, damping ratio) or 'F' (undamped)."""
    try:
        return Mode.parse(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def frequency_scale(text: str) -> FrequencySchedule:
    """Parse a --frequency-scale option 'Q:S[,Q:S...]' (own position -> frequency factor)."""
    try:
        return FrequencySchedule.parse(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def names(text: Optional[str]) -> List[str]:
    """Split a comma-separated list ('a, b,c' -> ['a', 'b', 'c']); None gives []."""
    return [name.strip() for name in (text or '').split(',') if name.strip()]


def check_positive(option: str, value: float) -> None:
    """Raise UsageError unless `value` of `option` is finite and > 0."""
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f'{option} must be finite and > 0, got {value}')
