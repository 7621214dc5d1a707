"""The frequency schedule: validation, parsing, interpolation (against hand and brute force)."""
import math

import numpy as np
import pytest

from vibration_shaping_ros.core.limits import Mode
from vibration_shaping_ros.core.schedule import FrequencySchedule


def test_factor_is_piecewise_linear_and_clamped():
    schedule = FrequencySchedule([0.0, 1.0, 2.0], [1.0, 1.5, 0.5])
    # hand values: (1 - x) * 1 + x * 1.5 at 0.25; halfway down at 1.5; clamped outside
    assert schedule.factor_at(0.25)[0] == pytest.approx(1.125, abs=1e-15)
    assert schedule.factor_at(1.5)[0] == pytest.approx(1.0, abs=1e-15)
    assert schedule.factor_at(-3.0)[0] == 1.0
    assert schedule.factor_at(7.0)[0] == 0.5
    assert schedule.factor_at(np.array([0.0, 2.0])).shape == (2, 1)


def test_modes_at_multiplies_every_mode_or_each_column():
    modes = (Mode(2.0, 0.02), Mode(7.0, 0.05))
    common = FrequencySchedule([0.0, 1.0], [1.0, 0.7])
    at = common.modes_at(modes, 0.5)
    assert [m.frequency_hz for m in at] == pytest.approx([2.0 * 0.85, 7.0 * 0.85])
    assert [m.damping for m in at] == [0.02, 0.05]
    per_mode = FrequencySchedule.from_frequencies([0.0, 1.0], [2.0, 7.0, 1.0, 6.0], modes,
                                                  dampings=[0.02, 0.05, 0.04, 0.1])
    at = per_mode.modes_at(modes, 1.0)
    assert [m.frequency_hz for m in at] == pytest.approx([1.0, 6.0])
    assert [m.damping for m in at] == pytest.approx([0.04, 0.1])
    assert per_mode.modes_at(modes, 0.25)[1].damping == pytest.approx(0.0625)


def test_factor_range_matches_a_dense_scan_for_a_non_monotone_law():
    schedule = FrequencySchedule([0.0, 0.3, 0.5, 0.9], [1.0, 0.6, 0.8, 1.4])
    for low, high in ((0.1, 0.8), (0.4, 0.45), (-1.0, 2.0), (0.85, 0.2)):
        dense = schedule.factor_at(np.linspace(min(low, high), max(low, high), 200001))[:, 0]
        lowest, highest = schedule.factor_range(low, high)
        assert lowest[0] == pytest.approx(dense.min(), abs=1e-5)
        assert highest[0] == pytest.approx(dense.max(), abs=1e-5)


def test_parse_and_its_errors():
    schedule = FrequencySchedule.parse('0:1, 0.5:1.2,1.5:0.7')
    assert schedule.positions.tolist() == [0.0, 0.5, 1.5]
    assert schedule.factors[:, 0].tolist() == [1.0, 1.2, 0.7]
    assert FrequencySchedule.parse('3:1.1').is_constant
    for bad in ('', '1', '1:2:3', 'a:1', '0:1,0:2', '1:1,0:2', '0:0', '0:-1', '0:nan'):
        with pytest.raises(ValueError):
            FrequencySchedule.parse(bad)


@pytest.mark.parametrize('positions, factors, dampings', [
    ([], [], None),
    ([0.0, 0.0], [1.0, 1.0], None),
    ([1.0, 0.0], [1.0, 1.0], None),
    ([0.0, math.inf], [1.0, 1.0], None),
    ([0.0, 1.0], [1.0], None),
    ([0.0, 1.0], [1.0, math.nan], None),
    ([0.0, 1.0], [1.0, 0.0], None),
    ([0.0, 1.0], [1.0, 1.0], [0.1, 1.0]),
    ([0.0, 1.0], [1.0, 1.0], [-0.1, 0.1]),
])
def test_bad_tables_are_refused(positions, factors, dampings):
    with pytest.raises(ValueError):
        FrequencySchedule(positions, factors, dampings)


def test_check_against_the_modes():
    modes = (Mode(2.0), Mode(7.0))
    FrequencySchedule([0.0], [[1.0, 1.0]]).check(modes)
    with pytest.raises(ValueError, match='columns'):
        FrequencySchedule([0.0], [[1.0, 1.0, 1.0]]).check(modes)
    with pytest.raises(ValueError, match='order'):
        FrequencySchedule([0.0, 1.0], [[1.0, 1.0], [4.0, 1.0]]).check(modes)
    with pytest.raises(ValueError, match='order'):
        FrequencySchedule.constant().check((Mode(7.0), Mode(2.0)))
    with pytest.raises(ValueError):
        FrequencySchedule.constant().check(())
    with pytest.raises(ValueError):
        FrequencySchedule([0.0, 1.0], [1.0, 2.0], joint='')
