"""Scheduled auto: today's auto where nothing changes, better where the modes move."""
import math

import pytest

from vibration_shaping_ros.core.auto import AutoPlanner
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.metrics import settle_time
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_auto import ScheduledAutoPlanner, TODAY
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis

LIMITS = JointLimits(1.0, 3.0, 30.0)
MODES = (Mode(3.0, 0.02),)


def test_a_constant_schedule_keeps_todays_auto():
    planner = ScheduledAutoPlanner(LIMITS, MODES, FrequencySchedule.constant())
    choice = planner.choose(0.0, 1.0)
    today = AutoPlanner(LIMITS, MODES).plan(0.0, 1.0)
    assert choice.label == TODAY
    assert choice.worst == pytest.approx(settle_time(
        ScheduledAxis(MODES, FrequencySchedule.constant()).along(1.0), today, 1e-4), abs=1e-12)
    assert planner.describe(choice.motion) == choice.describe()


def test_a_falling_mode_is_settled_sooner_than_today():
    schedule = FrequencySchedule([0.0, 1.0], [1.0, 0.7])
    planner = ScheduledAutoPlanner(LIMITS, MODES, schedule)
    choice = planner.choose(1.0, 0.0, 0.5)
    assert choice.motion.limit_violations() == ()
    today = choice.settles[TODAY]
    assert choice.label != TODAY and choice.worst < 0.5 * today
    # the reported worst is the core's settle time on the plant
    plant = ScheduledAxis(MODES, schedule).along(0.0)
    assert settle_time(plant, choice.motion, 1e-4) == choice.worst


def test_bad_arguments():
    with pytest.raises(ValueError):
        ScheduledAutoPlanner(LIMITS, MODES, FrequencySchedule.constant(), tolerance=0.0)
    with pytest.raises(ValueError):
        ScheduledAutoPlanner(LIMITS, MODES, FrequencySchedule.constant(), uncertainty=0.5)
    with pytest.raises(ValueError):
        ScheduledAutoPlanner(LIMITS, MODES, FrequencySchedule.constant(), tolerance=math.nan)


def test_todays_planners_are_kept_for_the_latest_goal_modes_only():
    planner = ScheduledAutoPlanner(LIMITS, MODES, FrequencySchedule([0.0, 1.0], [1.0, 0.7]),
                                   optimal=False)
    first = planner.today((Mode(3.0, 0.02),))
    assert planner.today((Mode(3.0, 0.02),)) is first and not first.optimal
    others = [planner.today((Mode(2.0 + 0.01 * k, 0.02),)) for k in range(16)]
    assert planner.today((Mode(2.15, 0.02),)) is others[-1]
    assert planner.today((Mode(3.0, 0.02),)) is not first  # the oldest was let go
