"""The auto method: no fixed candidate settles faster on the band; limits hold; several modes."""
import io
import json
import math

import pytest

from vibration_shaping_ros.cli import main
from vibration_shaping_ros.core.auto import (
    AutoPlanner, band_factors, Candidate, FITTED, negative_zv, OPTIMAL, robust_vtol)
from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import limits_ok, settle_time

ARM = JointLimits(1.5, 4.0, 40.0)
FAST = JointLimits(1.0, 20.0, 1000.0)
TOLERANCE = 1e-4


def _worst(motion, modes, factors):
    """Worst settle time over plants with every mode scaled by each factor (default step)."""
    return max(settle_time(FlexibleAxis.from_modes([m.scaled(x) for m in modes]), motion,
                           TOLERANCE) for x in factors)


def _fixed_candidates(planner):
    """Every candidate of `planner` that a MotionPlanner can plan by itself."""
    return [c for c in planner.candidates if c.profile not in (FITTED, OPTIMAL)]


@pytest.mark.parametrize('optimal', [True, False], ids=['all', 'shaped-only'])
@pytest.mark.parametrize('limits, mode, distance, uncertainty', [
    (ARM, Mode(3.2, 0.04), 0.3, 0.0),
    (FAST, Mode(16.5, 0.03), 0.02, 0.0),
    (ARM, Mode(4.5, 0.1), 0.8, 0.1),
])
def test_auto_worst_settle_is_at_most_every_fixed_candidate(limits, mode, distance, uncertainty,
                                                            optimal):
    # Brute force: every candidate a MotionPlanner can plan, settle_time on every plant. A
    # candidate whose move alone lasts longer than auto's worst settle cannot beat it.
    planner = AutoPlanner(limits, (mode,), TOLERANCE, uncertainty, band_points=3,
                          optimal=optimal)
    factors = band_factors(uncertainty, 3)
    motion = planner.plan(0.0, distance)
    mine = _worst(motion, (mode,), factors)
    assert mine == pytest.approx(planner.last_choice.best.worst, rel=1e-6)
    brute = {}
    for candidate in _fixed_candidates(planner):
        other = candidate.planner(limits, (mode,)).plan(0.0, distance)
        if other.duration < mine:
            brute[candidate.label] = _worst(other, (mode,), factors)
    # The fixed methods of the benchmark, through their method strings.
    for method in ('ruckig', 'ruckig+zv', 'ruckig+zvd', 'ruckig+ei', 'jerk_limited',
                   'damped_jerk', 'damped_jerk+zv', 'quintic+zvd'):
        other = MotionPlanner.from_method(method, limits, (mode,)).plan(0.0, distance)
        brute[method] = _worst(other, (mode,), factors)
    best = min(brute.values())
    assert mine <= best * (1.0 + 1e-6), (planner.describe(motion), min(brute, key=brute.get))
    assert limits_ok(motion, limits)


def test_auto_honours_every_limit_with_the_fitted_and_optimal_candidates():
    planner = AutoPlanner(ARM, (Mode(3.2, 0.04),), TOLERANCE)
    chosen = set()
    for distance in (0.05, 0.3, 1.0, -0.7):
        choice = planner.choose(0.1, 0.1 + distance)
        chosen.add(choice.best.candidate.profile)
        assert limits_ok(choice.motion, ARM), choice.describe()
        assert choice.motion.goal == pytest.approx(0.1 + distance, abs=1e-12)
        assert choice.motion.start_position == pytest.approx(0.1, abs=1e-12)
        plant = FlexibleAxis.from_modes([Mode(3.2, 0.04)])
        assert settle_time(plant, choice.motion, TOLERANCE) == pytest.approx(
            choice.best.worst, rel=1e-9)
    assert OPTIMAL in chosen


def test_fitted_ruckig_raises_the_reference_limits_and_stays_within_the_joints():
    planner = AutoPlanner(ARM, (Mode(3.2, 0.04),), TOLERANCE, optimal=False)
    choice = planner.choose(0.0, 0.3)
    assert choice.best.candidate.profile == FITTED, choice.describe()
    reference = choice.motion.planner
    assert max(reference.max_acceleration / ARM.max_acceleration,
               reference.max_jerk / ARM.max_jerk) > 1.01
    assert limits_ok(choice.motion, ARM)
    assert '[reference a x' in choice.describe()


def test_negative_zv_cancels_a_damped_mode_and_tends_to_zv():
    mode = Mode(2.0, 0.1)
    for negative in (0.25, 0.5, 1.0):
        shaper = negative_zv(mode, negative)
        assert shaper.residual_vibration(mode.frequency_hz, mode.damping) < 1e-12
        assert min(shaper.amplitudes) < 0.0
    assert negative_zv(mode, 1.0).duration == pytest.approx(mode.damped_period / 3)
    assert negative_zv(mode, 1e-9).duration == pytest.approx(mode.damped_period / 2, rel=1e-6)


def test_robust_vtol_balances_the_band():
    vtol = robust_vtol('ei', 0.1)
    assert 0.005 < vtol < 0.03
    assert robust_vtol('ei', 0.2) > vtol


def test_multi_mode_joint():
    modes = (Mode(2.5, 0.02), Mode(9.8, 0.06))
    limits = JointLimits(1.2, 3.0, 30.0)
    for optimal in (True, False):
        planner = AutoPlanner(limits, modes, TOLERANCE, 0.05, band_points=3, optimal=optimal)
        motion = planner.plan(0.0, 0.8)
        assert limits_ok(motion, limits)
        mine = _worst(motion, modes, band_factors(0.05, 3))
        assert math.isfinite(mine)
        for method in ('ruckig+zv', 'ruckig+zvd', 'damped_jerk+zv', 'damped_jerk+zvd'):
            other = MotionPlanner.from_method(method, limits, modes).plan(0.0, 0.8)
            assert mine <= _worst(other, modes, band_factors(0.05, 3)) * (1.0 + 1e-6)
        assert planner.describe(motion).startswith('auto: ')


def test_motion_planner_interface():
    modes = (Mode(3.2, 0.04),)
    planner = AutoPlanner(ARM, modes, 2e-4, 0.05)
    assert planner.method == 'auto' and planner.limits == ARM and planner.modes == modes
    motion = planner.plan(0.2, 0.9, start_time=3.0)
    assert motion.start_time == 3.0 and motion.goal == pytest.approx(0.9, abs=1e-12)
    text = planner.describe(motion)
    assert text.startswith('auto: ') and 'worst settle' in text and 'next best' in text
    assert planner.describe().startswith('auto (')
    hold = planner.hold(0.4, 1.0)
    assert hold.goal == 0.4 and hold.start_time == 1.0
    still = planner.plan(0.4, 0.4, 2.0)
    assert still.goal == 0.4
    # A replan mid-move (what the node does on a new goal) keeps every limit.
    replanned = motion.replanned(3.2, 0.0)
    assert replanned.goal == pytest.approx(0.0, abs=1e-12)
    assert not replanned.limit_violations(3.2)


def test_choice_cost_and_candidates():
    planner = AutoPlanner(ARM, (Mode(3.2, 0.04),), TOLERANCE, 0.1)
    choice = planner.choose(0.0, 1.0)
    assert choice.elapsed_s < 10.0 and choice.candidates > 50 and choice.simulations > 0
    labels = {c.label for c in planner.candidates}
    assert any('Vtol 5 %' in label for label in labels)
    assert any('2hump_ei' in label and 'Vtol 5 %' not in label for label in labels)
    assert any('m=2' in label for label in labels)
    assert any('(also on mode 1)' in label for label in labels)
    assert Candidate('ruckig', 'zv').planner(ARM, ()).method == 'ruckig+zv'
    with pytest.raises(ValueError):
        Candidate(FITTED, 'zv').planner(ARM, ())


def test_bad_arguments():
    mode = (Mode(3.2, 0.04),)
    with pytest.raises(ValueError):
        AutoPlanner(ARM, mode, 0.0)
    with pytest.raises(ValueError):
        AutoPlanner(ARM, mode, 1e-4, 0.6)
    with pytest.raises(ValueError):
        AutoPlanner(ARM, mode, 1e-4, 0.1, band_points=4)
    with pytest.raises(ValueError):
        AutoPlanner(JointLimits(1.0, 1.0, 1.0, 0.0, 1.0), mode).plan(0.0, 2.0)


def test_cli_plan_and_compare_with_auto():
    out = io.StringIO()
    import contextlib
    with contextlib.redirect_stdout(out):
        status = main(['plan', '--goal', '0.5', '--vmax', '1.5', '--amax', '4', '--jmax', '40',
                       '--mode', '3.2:0.04', '--method', 'auto', '--uncertainty', '0.05',
                       '--json'])
    assert status == 0
    summary = json.loads(out.getvalue())
    assert summary['method'] == 'auto' and summary['limits_ok']
    assert summary['description'].startswith('auto: ')
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(['compare', '--goal', '0.5', '--vmax', '1.5', '--amax', '4', '--jmax',
                       '40', '--mode', '3.2:0.04', '--methods', 'ruckig+zv,auto', '--json'])
    assert status == 0
    rows = {row['method']: row for row in json.loads(out.getvalue())}
    assert rows['auto']['settle_time_s'] <= rows['ruckig+zv']['settle_time_s'] * (1 + 1e-6)
    assert main(['plan', '--goal', '0.5', '--vmax', '1', '--amax', '4', '--mode', '3:0.1',
                 '--method', 'auto', '--tolerance', '-1']) == 2
