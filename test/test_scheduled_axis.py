"""
The time-varying plant: against scipy's solve_ivp, the constant case, its order, metrics.

The reference integrates the same model with its own quintic Hermite (a 6 x 6 solve per
interval, not core/hermite.py) and its own frequency law (np.interp on the table): DOP853 at
rtol 1e-12 per interval, on short motions of few intervals (each reference well under 1 s).
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.hermite import interpolant, QUINTIC
from vibration_shaping_ros.core.limits import JointLimits, Mode
from vibration_shaping_ros.core.methods import MotionPlanner
from vibration_shaping_ros.core.metrics import settle_time, simulate_motion
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis

MODES = (Mode(4.0, 0.02), Mode(11.0, 0.05))


def smooth(t, duration, distance):
    """Rest-to-rest septic (p, v, a) from 0 to `distance` in `duration` s, then at rest."""
    x = np.clip(np.asarray(t) / duration, 0.0, 1.0)
    p = distance * (35 * x ** 4 - 84 * x ** 5 + 70 * x ** 6 - 20 * x ** 7)
    v = distance * (140 * x ** 3 - 420 * x ** 4 + 420 * x ** 5 - 140 * x ** 6) / duration
    a = distance * (420 * x ** 2 - 1680 * x ** 3 + 2100 * x ** 4 - 840 * x ** 5) / duration ** 2
    return p, v, a


def quintic(h, s0, s1):
    """Ascending coefficients of the quintic matching (p, v, a) at 0 and h."""
    rows = [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
            [1, h, h ** 2, h ** 3, h ** 4, h ** 5], [0, 1, 2 * h, 3 * h ** 2, 4 * h ** 3,
                                                     5 * h ** 4],
            [0, 0, 2, 6 * h, 12 * h ** 2, 20 * h ** 3]]
    return np.linalg.solve(np.array(rows, dtype=float), np.concatenate([s0, s1]))


def reference(modes, law, t, actuator, scheduling=None):
    """Deflection at the sample times by solve_ivp; `law(s)` -> (factors (K,), dampings (K,))."""
    samples = np.array(actuator)
    own = samples if scheduling is None else np.array(scheduling)
    omega = np.array([mode.omega for mode in modes])
    y, out = np.zeros(2 * len(modes)), [0.0]
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        q = quintic(h, samples[:, i], samples[:, i + 1])
        s = quintic(h, own[:, i], own[:, i + 1])
        jerkless = q[2:] * np.array([2.0, 6.0, 12.0, 20.0])

        def rhs(tau, y, q=jerkless, s=s):
            factors, zetas = law(np.polyval(s[::-1], tau))
            w = omega * factors
            e, rate = y[0::2], y[1::2]
            derivative = np.empty_like(y)
            derivative[0::2] = rate
            derivative[1::2] = -w * w * e - 2.0 * zetas * w * rate - np.polyval(q[::-1], tau)
            return derivative

        y = solve_ivp(rhs, (0.0, h), y, method='DOP853', rtol=1e-12, atol=1e-15).y[:, -1]
        out.append(y[0::2].sum())
    return np.array(out)


def grid():
    """Return the times of a 0.6 s move every 30 ms, then 0.3 s at rest (25 intervals)."""
    return np.concatenate([np.linspace(0.0, 0.6, 21), np.linspace(0.6, 0.9, 6)[1:]])


def test_own_position_schedule_matches_solve_ivp():
    # 40 % fall of every mode over the move, a kink halfway (crossed inside an interval)
    schedule = FrequencySchedule([0.0, 0.47, 1.0], [1.0, 0.8, 0.6])
    t = grid()
    p, v, a = smooth(t, 0.6, 1.0)
    got = ScheduledAxis(MODES, schedule).simulate(t, p, v, a).deflection
    zetas = np.array([mode.damping for mode in MODES])
    expected = reference(MODES, lambda s: (np.interp(s, [0.0, 0.47, 1.0], [1.0, 0.8, 0.6]),
                                           zetas), t, (p, v, a))
    # the stated bound: about N rtol (1e-10) of the state scale; observed ~5e-12 relative
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))


def test_other_joint_schedule_with_damping_matches_solve_ivp():
    # per-mode frequencies and dampings in another joint's position (it swings 0 -> 0.8 -> 0.2)
    schedule = FrequencySchedule.from_frequencies(
        [0.0, 0.5, 1.0], [4.0, 11.0, 5.0, 9.0, 2.5, 8.0], MODES,
        dampings=[0.02, 0.05, 0.05, 0.03, 0.01, 0.1], joint='elbow')
    t = grid()
    p, v, a = smooth(t, 0.6, -0.5)
    first = np.array(smooth(t, 0.45, 0.8))
    second = np.array(smooth(t - 0.45, 0.3, -0.6))
    elbow = first + second
    got = ScheduledAxis(MODES, schedule).simulate(t, p, v, a, scheduling=elbow).deflection
    positions = [0.0, 0.5, 1.0]

    def law(s):
        factors = [np.interp(s, positions, [4.0, 5.0, 2.5]) / 4.0,
                   np.interp(s, positions, [11.0, 9.0, 8.0]) / 11.0]
        zetas = [np.interp(s, positions, [0.02, 0.05, 0.01]),
                 np.interp(s, positions, [0.05, 0.03, 0.1])]
        return np.array(factors), np.array(zetas)

    expected = reference(MODES, law, t, (p, v, a), elbow)
    assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected))


def test_constant_schedules_are_the_exact_simulation_bit_for_bit():
    t = np.linspace(0.0, 0.5, 251)
    p, v, a = smooth(t, 0.4, 0.3)
    today = FlexibleAxis.from_modes(MODES).simulate(t, p, v, a, keep_states=True)
    same = ScheduledAxis(MODES, FrequencySchedule.constant()).simulate(t, p, v, a,
                                                                       keep_states=True)
    assert np.array_equal(same.deflection, today.deflection)
    assert np.array_equal(same.states, today.states)
    scaled = ScheduledAxis(MODES, FrequencySchedule.constant(0.7)).simulate(t, p, v, a)
    exact = FlexibleAxis.from_modes([Mode(2.8, 0.02), Mode(7.7, 0.05)]).simulate(t, p, v, a)
    # 4 x 0.7 is 2.8000000000000003 in floats: equal to the rounding of the frequencies
    assert np.max(np.abs(scaled.deflection - exact.deflection)) <= 1e-12 * np.max(
        np.abs(exact.deflection))


def test_a_resting_scheduling_joint_gives_the_frozen_plant_within_1e_12():
    schedule = FrequencySchedule([0.0, 1.0], [1.0, 0.5], joint='elbow')
    plant = ScheduledAxis(MODES, schedule)
    t = np.linspace(0.0, 0.5, 101)
    p, v, a = smooth(t, 0.4, 0.3)
    rest = (np.full_like(t, 0.3), np.zeros_like(t), np.zeros_like(t))
    got = plant.simulate(t, p, v, a, scheduling=rest).deflection
    exact = plant.at(0.3).simulate(t, p, v, a).deflection
    assert np.max(np.abs(got - exact)) <= 1e-12 * np.max(np.abs(exact))


def test_state_within_is_the_simulation_of_the_part_interval():
    schedule = FrequencySchedule([0.0, 0.2, 1.0], [1.0, 0.7, 0.9])
    plant = ScheduledAxis(MODES, schedule)
    h, tau = 0.05, 0.031
    s0, s1 = np.array(smooth(0.1, 0.3, 1.0)), np.array(smooth(0.15, 0.3, 1.0))
    state = np.array([1e-3, -2e-2, 3e-4, 1e-2])
    poly = interpolant(QUINTIC, s1[0] - s0[0], s0[1], s0[2], s1[1], s1[2], h)
    inside = [s0[0] + np.polyval(poly[::-1], tau),
              np.polyval(np.polyder(poly[::-1]), tau),
              np.polyval(np.polyder(poly[::-1], 2), tau)]
    part = plant.simulate([0.0, tau], [s0[0], inside[0]], [s0[1], inside[1]],
                          [s0[2], inside[2]], x0=state)
    got = plant.state_within(state, h, tuple(s0), tuple(s1), tau)
    assert np.max(np.abs(got - part.state)) <= 1e-12 * np.max(np.abs(part.state))
    assert np.array_equal(plant.state_within(state, h, tuple(s0), tuple(s1), 0.0), state)


@pytest.mark.parametrize('rtol', [1e-8, 1e-12])
def test_one_step_is_the_simulation_of_one_interval(rtol):
    # rtol 1e-8: the one-batch path of short steps; 1e-12: it refines (propagators)
    plant = ScheduledAxis(MODES, FrequencySchedule([0.0, 1.0], [1.0, 0.6]), rtol=rtol)
    state = np.array([1e-3, 2e-2, -2e-4, 1e-2])
    s0, s1 = (0.3, 1.0, 0.5), (0.302, 1.0, 0.4)
    interval = plant.simulate([0.0, 0.002], *zip(s0, s1), x0=state).state
    assert np.max(np.abs(plant.step(state, 0.002, s0, s1) - interval)) <= 1e-12 * np.max(
        np.abs(interval))
    other = ((0.5, -1.0, 0.0), (0.498, -1.0, 0.0))
    interval = plant.simulate([0.0, 0.002], *zip(s0, s1), x0=state,
                              scheduling=tuple(zip(*other))).state
    assert np.max(np.abs(plant.step(state, 0.002, s0, s1, other) - interval)) <= 1e-12 * np.max(
        np.abs(interval))


def test_the_magnus_step_is_of_order_four():
    # one interval with a steep law, fixed sub-steps: halving them divides the error by ~16
    # (without the commutator the method is of order 2: ~4)
    plant = ScheduledAxis((Mode(4.0, 0.05),), FrequencySchedule([0.0, 1.0], [1.0, 0.3]))
    h = np.array([0.2])
    poly = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])          # s from 0 to 1 in the step
    owner = np.zeros(1, dtype=int)

    def propagator(pieces):
        edges = np.linspace(0.0, 1.0, pieces + 1)
        return plant._compose(1, h, poly, np.repeat(owner, pieces), edges[:-1], edges[1:])

    exact = propagator(1024)
    errors = [np.max(np.abs(propagator(n) - exact)) for n in (4, 8, 16)]
    assert 12.0 < errors[0] / errors[1] < 20.0
    assert 12.0 < errors[1] / errors[2] < 20.0


def test_metrics_see_the_frozen_plant_after_the_motion():
    limits = JointLimits(1.0, 4.0, 40.0)
    motion = MotionPlanner.from_method('ruckig+zvd', limits, MODES[:1]).plan(0.0, 1.0, 0.0)
    flat = ScheduledAxis(MODES[:1], FrequencySchedule.constant())
    assert settle_time(flat.along(1.0), motion, 1e-4) == settle_time(
        FlexibleAxis.from_modes(MODES[:1]), motion, 1e-4)
    falling = ScheduledAxis(MODES[:1], FrequencySchedule([0.0, 1.0], [1.0, 0.6]))
    plant = falling.along(1.0)
    response = simulate_motion(plant, motion)
    assert plant.damped_omegas == pytest.approx(falling.at(1.0).damped_omegas)
    direct = falling.simulate(response.times, *response.samples)
    assert np.array_equal(response.deflection, direct.deflection)
    # the ZVD tuned to the start frequency leaves a residual on the falling plant
    assert settle_time(plant, motion, 1e-4) > 2.0 * motion.duration


def test_bad_input_is_refused():
    schedule = FrequencySchedule([0.0, 1.0], [1.0, 0.5])
    plant = ScheduledAxis(MODES, schedule)
    with pytest.raises(ValueError):
        plant.simulate([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        plant.simulate([0.0, 1.0], [0.0, np.nan], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        plant.simulate([0.0, 1.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0],
                       scheduling=([0.0], [0.0], [0.0]))
    with pytest.raises(ValueError):
        ScheduledAxis(MODES, schedule, rtol=0.0)
    with pytest.raises(ValueError):
        ScheduledAxis(MODES[::-1], schedule)
