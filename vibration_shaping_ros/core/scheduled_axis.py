"""
A flexible joint whose modes follow a frequency schedule, simulated with a bounded error.

Each mode k obeys e_k'' + 2 z_k(s) w_k(s) e_k' + w_k(s)^2 e_k = -gamma_k q0'' with s(t) the
scheduling position (core/schedule.py): the joint's own actuator position q0, or another
joint's. State layout and actuator input are FlexibleAxis.from_modes's: (e_1, e_1', e_2, ...),
the samples (t_i, p_i, v_i, a_i) rebuilt by the quintic Hermite polynomial (q0'' a cubic in
each interval); another joint's scheduling position is rebuilt the same way from its samples.

Integrator. Per mode, the state and the cubic input (a chain of integrators, as in
flexible_axis.py) make a linear system z' = M(t) z. Each interval is cut at the instants where
s(t) crosses a table position (the law has a kink there) and into sub-steps with
|h w| (1 + 2 z) <= 1/2; each sub-step is the exponential of the fourth-order Magnus exponent
(two Gauss points t1 < t2 of the sub-step of width h):

    Omega = h/2 (M(t1) + M(t2)) + sqrt(3)/12 h^2 [M(t2), M(t1)]

Error bound. The local error of an interval is estimated by step doubling: with the sub-steps
halved, |P_fine - P_coarse| / 15 (order 4) for the propagator's action on the state scale and
on the interval's input. The sub-steps are halved until that estimate is at most `rtol` times
the state scale of each mode (|e| ~ |gamma| max|q0''| / w_min^2, |e'| that times w_max), and the
fine propagator is kept. The global error after N intervals is then at most about N rtol times
the scale times the growth of the transition (bounded by sqrt(w_max / w_min) for a lightly
damped mode whose frequency varies slowly). When the frequency is constant within a sub-step
the Magnus exponent is exactly h M: the step is flexible_axis.py's exact exponential (to
rounding), and a schedule with the same factor everywhere is simulated by FlexibleAxis itself.

After the motion the actuator rests and the plant is time-invariant at the final scheduling
position: `along` gives metrics.py (settle times, residuals) that view.

Units: time in s, positions in the joint's unit (m or rad), frequencies in Hz.
"""
from __future__ import annotations

import math
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from .flexible_axis import _hermite_input_map, FlexibleAxis, SimulationResult
from .hermite import interpolant, QUINTIC
from .limits import Mode
from .schedule import FrequencySchedule

DEFAULT_RTOL = 1e-10
"""Allowed local error of one interval, relative to the state scale (module docstring)."""

MAX_HALVINGS = 20
"""Halvings of an interval's sub-steps before the simulation gives up (RuntimeError)."""

Trajectory = Tuple[np.ndarray, np.ndarray, np.ndarray]
"""Samples (positions, velocities, accelerations) of a scheduling joint."""

_SPAN = 0.5                  # largest h w (1 + 2 z) of a first sub-step
_GAUSS = math.sqrt(3.0) / 6.0
_COMMUTATOR = math.sqrt(3.0) / 12.0
_BISECTIONS = 60             # instants of the kinks, in normalised time (2^-60)
_TAYLOR = 16                # terms of the exponential's series: 2^-17 / 17! < 1e-20
_INPUTS = 4                  # the cubic input's chain: U, U', U'', U''' (normalised time)


def _polynomial(times: np.ndarray, p: np.ndarray, v: np.ndarray,
                a: np.ndarray) -> np.ndarray:
    """Ascending coefficients (N, 6) of each interval's quintic in normalised time, absolute."""
    h = np.diff(times)
    local = interpolant(QUINTIC, np.diff(p), v[:-1], a[:-1], v[1:], a[1:], h)
    poly = local * h[:, None] ** np.arange(6)
    poly[:, 0] = p[:-1]
    return poly


def cubic_inputs(times: np.ndarray, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Cubic input U (N, 4) of each quintic Hermite interval (flexible_axis.py's, normalised)."""
    data = np.column_stack([v[:-1], a[:-1], np.diff(p), v[1:], a[1:]])
    steps = np.diff(times)
    # one map per step length (to the picosecond, as FlexibleAxis caches its steps)
    keys, first, index = np.unique(np.rint(steps * 1e12), return_index=True,
                                   return_inverse=True)
    maps = np.stack([_hermite_input_map(steps[i]) for i in first])
    return np.einsum('nij,nj->ni', maps[index.reshape(-1)], data)


def _exponential(matrices: np.ndarray) -> np.ndarray:
    """
    Matrix exponentials of a batch (..., n, n): Taylor series after scaling and squaring.

    The batch is scaled by 2^-j until every matrix has an infinity norm <= 1/2; the series
    is cut after _TAYLOR terms (the first omitted is below 1e-20 of the identity), then
    squared j times.
    """
    norm = float(np.max(np.sum(np.abs(matrices), axis=-1))) if matrices.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = matrices / 2.0 ** squarings
    identity = np.eye(matrices.shape[-1])
    result = identity + scaled / _TAYLOR
    for term in range(_TAYLOR - 1, 0, -1):
        result = identity + (scaled @ result) / term
    for _ in range(squarings):
        result = result @ result
    return result


def _horner(poly: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Values of the polynomials (..., 6) at sigma (...)."""
    value = np.zeros(sigma.shape)
    for c in range(poly.shape[-1] - 1, -1, -1):
        value = value * sigma + poly[..., c]
    return value


class ScheduledAxis:
    """
    Modal plant (FlexibleAxis.from_modes) whose modes follow a FrequencySchedule.

    `modes` in increasing order of frequency, the schedule's factors relative to them;
    `participation` gamma_k (1 by default); `rtol` the local error bound (module docstring).
    """

    def __init__(self, modes: Sequence[Mode], schedule: FrequencySchedule,
                 participation: Optional[Sequence[float]] = None,
                 rtol: float = DEFAULT_RTOL) -> None:
        """Check the schedule against the modes and prepare the base plant."""
        self.modes = tuple(modes)
        schedule.check(self.modes)
        if not (math.isfinite(rtol) and rtol > 0.0):
            raise ValueError(f'rtol must be finite and > 0, got {rtol!r}')
        self.schedule = schedule
        self.rtol = float(rtol)
        self._base = FlexibleAxis.from_modes(self.modes, participation)
        self.participation = self._base.participation
        self._omega = np.array([mode.omega for mode in self.modes])
        self._zeta = np.array([mode.damping for mode in self.modes])
        factors = np.broadcast_to(schedule.factors, (len(schedule.positions), len(self.modes)))
        zetas = (np.broadcast_to(self._zeta, factors.shape) if schedule.dampings is None else
                 np.broadcast_to(schedule.dampings, factors.shape))
        self._omega_low = self._omega * factors.min(axis=0)
        self._omega_high = self._omega * factors.max(axis=0)
        self._rate = float(np.max(self._omega_high * (1.0 + 2.0 * zetas.max(axis=0))))

    @property
    def order(self) -> int:
        """Return the number of states (twice the number of modes)."""
        return 2 * len(self.modes)

    def at(self, position: float) -> FlexibleAxis:
        """Return the time-invariant plant at the scheduling `position`."""
        return FlexibleAxis.from_modes(self.schedule.modes_at(self.modes, position),
                                       self.participation)

    def along(self, final: float,
              scheduling: Optional[Callable[[np.ndarray], Trajectory]] = None
              ) -> 'PlantAlong':
        """Return the plant metrics.py simulates a motion on (see PlantAlong)."""
        return PlantAlong(self, final, scheduling)

    # ----------------------------------------------------------------- the law
    def _matrices(self, h: np.ndarray, position: np.ndarray) -> np.ndarray:
        """Augmented matrices (..., K, 6, 6) times h at the scheduling `position` (...)."""
        factors = self.schedule.factor_at(position)                    # (..., 1 or K)
        omega = self._omega * factors
        dampings = self.schedule.damping_at(position)
        zeta = self._zeta if dampings is None else np.broadcast_to(dampings, omega.shape)
        mat = np.zeros(omega.shape + (2 + _INPUTS, 2 + _INPUTS))
        scale = h[..., None]
        mat[..., 0, 1] = scale
        mat[..., 1, 0] = -omega ** 2 * scale
        mat[..., 1, 1] = -2.0 * zeta * omega * scale
        mat[..., 1, 2] = -self.participation * scale
        for i in range(_INPUTS - 1):
            mat[..., 2 + i, 3 + i] = 1.0
        return mat

    def _kinks(self, poly: np.ndarray, end: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Intervals and normalised instants in (0, end) where s crosses a table position."""
        steps, instants = [], []
        first, last = poly[:, 0], _horner(poly, end)
        for position in self.schedule.positions:
            crossing = np.flatnonzero((first - position) * (last - position) < 0.0)
            if not crossing.size:
                continue
            low, high = np.zeros(crossing.size), end[crossing].copy()
            below = first[crossing] < position
            for _ in range(_BISECTIONS):
                middle = 0.5 * (low + high)
                same = (_horner(poly[crossing], middle) < position) == below
                low, high = np.where(same, middle, low), np.where(same, high, middle)
            steps.append(crossing)
            instants.append(0.5 * (low + high))
        if not steps:
            return np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(steps), np.concatenate(instants)

    def _partition(self, h: np.ndarray, poly: np.ndarray, end: np.ndarray
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First sub-steps (owner, low, high in normalised time), cut at the kinks."""
        pieces = np.maximum(1, np.ceil(h * end * self._rate / _SPAN)).astype(int)
        kink_steps, kink_instants = self._kinks(poly, end)
        plain = np.setdiff1d(np.arange(len(h)), kink_steps)
        counts = pieces[plain]
        owner = np.repeat(plain, counts)
        within = np.arange(owner.size) - np.repeat(np.cumsum(counts) - counts, counts)
        size = np.repeat(end[plain] / counts, counts)
        owners, lows, highs = [owner], [within * size], [(within + 1) * size]
        for step in np.unique(kink_steps):
            cuts = np.sort(kink_instants[kink_steps == step])
            bounds = np.concatenate([[0.0], cuts, [end[step]]])
            for low, high in zip(bounds[:-1], bounds[1:]):
                grid = np.linspace(low, high, pieces[step] + 1)
                owners.append(np.full(pieces[step], step))
                lows.append(grid[:-1])
                highs.append(grid[1:])
        owner, low, high = np.concatenate(owners), np.concatenate(lows), np.concatenate(highs)
        order = np.lexsort((low, owner))
        return owner[order], low[order], high[order]

    def _compose(self, count: int, h: np.ndarray, poly: np.ndarray, owner: np.ndarray,
                 low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """Product (count, K, 6, 6) of the sub-steps' Magnus exponentials, per interval."""
        width = high - low
        middle = 0.5 * (low + high)
        first = middle - _GAUSS * width
        second = middle + _GAUSS * width
        m1 = self._matrices(h[owner], _horner(poly[owner], first))
        m2 = self._matrices(h[owner], _horner(poly[owner], second))
        w = width[:, None, None, None]
        omega = 0.5 * w * (m1 + m2) + _COMMUTATOR * w * w * (m2 @ m1 - m1 @ m2)
        factors = _exponential(omega)
        total = np.broadcast_to(np.eye(2 + _INPUTS),
                                (count, len(self.modes), 2 + _INPUTS, 2 + _INPUTS)).copy()
        # sub-steps of an interval are contiguous and in order: compose them by rank
        start = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
        rank = np.arange(owner.size) - np.repeat(start, np.diff(np.append(start, owner.size)))
        for position in range(int(rank.max()) + 1):
            chosen = rank == position
            total[owner[chosen]] = factors[chosen] @ total[owner[chosen]]
        return total

    def propagators(self, h: np.ndarray, inputs: np.ndarray, poly: np.ndarray,
                    scale: np.ndarray, end: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Propagators (N, K, 6, 6) of the intervals from their start to `end` (normalised).

        Mode k's (e, e', U) at `end` is P[i, k] (e, e', U) at the start, U the cubic input of
        flexible_axis.py (normalised time); `inputs` (N, 4) the intervals' U, `poly` (N, 6)
        the scheduling position in normalised time, `scale` (K, 2) the state scale. Raises
        RuntimeError if an interval misses rtol after MAX_HALVINGS halvings.
        """
        count = len(h)
        end = np.ones(count) if end is None else end
        owner, low, high = self._partition(h, poly, end)
        coarse = self._compose(count, h, poly, owner, low, high)
        result = np.empty_like(coarse)
        pending = np.arange(count)
        for _ in range(MAX_HALVINGS):
            middle = 0.5 * (low + high)
            owner = np.repeat(owner, 2)
            low, high = (np.column_stack([low, middle]).reshape(-1),
                         np.column_stack([middle, high]).reshape(-1))
            fine = self._compose(count, h, poly, owner, low, high)[pending]
            change = fine - coarse[pending]
            on_state = np.abs(change[..., :2, :2]) @ scale[None, :, :, None]
            on_input = np.abs(change[..., :2, 2:] @ inputs[pending][:, None, :, None])
            error = (on_state + on_input)[..., 0] / 15.0                 # (n, K, 2)
            done = np.all(error <= self.rtol * scale[None], axis=(-2, -1))
            result[pending[done]] = fine[done]
            keep = np.isin(owner, pending[~done])
            pending = pending[~done]
            if not pending.size:
                return result
            coarse = np.zeros_like(result)
            coarse[pending] = fine[~done]
            owner, low, high = owner[keep], low[keep], high[keep]
        raise RuntimeError(f'the scheduled simulation missed rtol {self.rtol} on '
                           f'{pending.size} intervals after {MAX_HALVINGS} halvings')

    def _scale(self, acceleration: float, x0: np.ndarray) -> np.ndarray:
        """State scale (K, 2) of each mode: (|e|, |e'|) the error is measured against."""
        static = np.abs(self.participation) * acceleration / self._omega_low ** 2
        initial = np.maximum(np.abs(x0[:, 0]), np.abs(x0[:, 1]) / self._omega_low)
        deflection = np.maximum(np.maximum(static, initial), 1e-300)
        return np.column_stack([deflection, deflection * self._omega_high])

    # ----------------------------------------------------------------- simulation
    def simulate(self, times: ArrayLike, positions: ArrayLike, velocities: ArrayLike,
                 accelerations: ArrayLike, x0: Optional[ArrayLike] = None,
                 keep_states: bool = False, scheduling: Optional[Trajectory] = None
                 ) -> SimulationResult:
        """
        Response to the actuator samples (s, unit, unit/s, unit/s^2), as FlexibleAxis's.

        `scheduling`: the scheduling joint's (positions, velocities, accelerations) at the
        same times; None: the joint's own samples. A constant schedule is FlexibleAxis's.
        """
        if self.schedule.is_constant:
            return self.at(float(self.schedule.positions[0])).simulate(
                times, positions, velocities, accelerations, x0, keep_states)
        t, p, v, acc = (np.asarray(row, dtype=float).reshape(-1)
                        for row in (times, positions, velocities, accelerations))
        sp, sv, sa = (p, v, acc) if scheduling is None else (
            np.asarray(row, dtype=float).reshape(-1) for row in scheduling)
        if not len(t) or any(len(row) != len(t) for row in (p, v, acc, sp, sv, sa)):
            raise ValueError('times, samples and scheduling samples need one, equal, '
                             'non-zero length')
        if not all(np.all(np.isfinite(row)) for row in (t, p, v, acc, sp, sv, sa)):
            raise ValueError('samples must be finite')
        h = np.diff(t)
        if np.any(h <= 0.0):
            raise ValueError('times must be strictly increasing')
        x = (np.zeros(self.order) if x0 is None
             else np.array(x0, dtype=float).reshape(self.order))
        states = np.empty((len(t), self.order))
        states[0] = x
        if len(h):
            inputs = cubic_inputs(t, p, v, acc)                           # (N, 4)
            scale = self._scale(float(np.max(np.abs(acc))), x.reshape(-1, 2))
            prop = self.propagators(h, inputs, _polynomial(t, sp, sv, sa), scale)
            phi = prop[..., :2, :2]
            forcing = (prop[..., :2, 2:] @ inputs[:, None, :, None])[..., 0]   # (N, K, 2)
            modal = x.reshape(-1, 2).copy()
            for i in range(len(h)):
                modal = (phi[i] @ modal[..., None])[..., 0] + forcing[i]
                states[i + 1] = modal.reshape(-1)
            x = states[-1].copy()
        return SimulationResult(times=t, deflection=states[:, 0::2].sum(axis=1),
                                deflection_rate=states[:, 1::2].sum(axis=1), state=x,
                                states=states if keep_states else None)

    def step(self, state: np.ndarray, h: float, s0: Tuple[float, float, float],
             s1: Tuple[float, float, float],
             scheduling: Optional[Tuple[Tuple[float, float, float],
                                        Tuple[float, float, float]]] = None) -> np.ndarray:
        """
        State after one interval of h s from actuator sample s0 to s1 (p, v, a), as simulate.

        `scheduling`: the scheduling joint's samples at both ends (None: s0 and s1).

        Short steps (h w (1 + 2 z) <= 1/2, no table position crossed) are one sub-step and
        its halves, all in one batch, accepted by the same step-doubling estimate as
        `propagators`; the others go through `propagators`.
        """
        if self.schedule.is_constant:
            frozen = self.at(float(self.schedule.positions[0]))
            return frozen.step(state, h, s0, s1)
        modal = np.asarray(state, dtype=float).reshape(-1, 2)
        first, last = (s0, s1) if scheduling is None else scheduling
        t = np.array([0.0, float(h)])
        inputs = _hermite_input_map(float(h)) @ np.array(
            [s0[1], s0[2], s1[0] - s0[0], s1[1], s1[2]], dtype=float)
        poly = _polynomial(t, *(np.array([first[i], last[i]], dtype=float) for i in range(3)))
        scale = self._scale(max(abs(s0[2]), abs(s1[2])), modal)
        low, high = sorted((float(first[0]), float(last[0])))
        crossed = np.any((self.schedule.positions > low) & (self.schedule.positions < high))
        prop = None
        if h * self._rate <= _SPAN and not crossed:
            centres = np.array([0.5, 0.25, 0.75])
            widths = np.array([1.0, 0.5, 0.5])
            gauss = np.concatenate([centres - _GAUSS * widths, centres + _GAUSS * widths])
            m = self._matrices(np.full(6, float(h)), _horner(poly[0], gauss))
            w = widths[:, None, None, None]
            m1, m2 = m[:3], m[3:]
            factors = _exponential(0.5 * w * (m1 + m2)
                                   + _COMMUTATOR * w * w * (m2 @ m1 - m1 @ m2))
            fine = factors[2] @ factors[1]
            change = fine - factors[0]
            error = (np.abs(change[:, :2, :2]) @ scale[..., None]
                     + np.abs(change[:, :2, 2:] @ inputs)[..., None])[..., 0] / 15.0
            if np.all(error <= self.rtol * scale):
                prop = fine
        if prop is None:
            prop = self.propagators(t[1:], inputs[None], poly, scale)[0]
        return ((prop[:, :2, :2] @ modal[..., None])[..., 0]
                + prop[:, :2, 2:] @ inputs).reshape(-1)

    def end_weights(self, times: ArrayLike, scheduling: Trajectory,
                    acceleration: float) -> np.ndarray:
        """
        Weights W (N, K, 2, 4): the state at times[-1] from rest is sum_i W[i] U_i.

        U_i the cubic input of interval i (cubic_inputs) of any actuator motion, the plant
        scheduled along `scheduling` (positions, velocities, accelerations at `times`);
        `acceleration` (unit/s^2) sets the state scale of the error bound.
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        sp, sv, sa = (np.asarray(row, dtype=float).reshape(-1) for row in scheduling)
        if len(t) < 2 or np.any(np.diff(t) <= 0.0):
            raise ValueError('the weights need at least two strictly increasing times')
        scale = self._scale(float(acceleration), np.zeros((len(self.modes), 2)))
        inputs = np.column_stack([np.full(len(t) - 1, float(acceleration)),
                                  np.zeros((len(t) - 1, _INPUTS - 1))])
        prop = self.propagators(np.diff(t), inputs, _polynomial(t, sp, sv, sa), scale)
        phi = prop[..., :2, :2]
        # products Phi_{N-1} ... Phi_i by doubling (log2 N batched products)
        suffix, span = phi.copy(), 1
        while span < len(phi):
            suffix[:-span] = suffix[span:] @ suffix[:-span]
            span *= 2
        to_end = np.empty_like(phi)
        to_end[:-1] = suffix[1:]
        to_end[-1] = np.eye(2)
        return to_end @ prop[..., :2, 2:]

    def state_within(self, state: ArrayLike, h: float, s0: Tuple[float, float, float],
                     s1: Tuple[float, float, float], tau: float) -> np.ndarray:
        """State at tau in [0, h] s inside the interval s0 -> s1 (own-position schedule)."""
        h, tau = float(h), float(tau)
        if not h > 0.0:
            raise ValueError(f'step must be > 0, got {h!r}')
        if self.schedule.is_constant:
            frozen = self.at(float(self.schedule.positions[0]))
            return frozen.state_within(state, h, s0, s1, tau)
        modal = np.asarray(state, dtype=float).reshape(-1, 2)
        fraction = min(max(tau / h, 0.0), 1.0)
        if fraction == 0.0:
            return modal.reshape(-1).copy()
        t = np.array([0.0, h])
        p, v, a = (np.array([s0[i], s1[i]], dtype=float) for i in range(3))
        inputs = _hermite_input_map(h) @ np.array([v[0], a[0], p[1] - p[0], v[1], a[1]])
        scale = self._scale(max(abs(a[0]), abs(a[1])), modal)
        prop = self.propagators(np.array([h]), inputs[None], _polynomial(t, p, v, a), scale,
                                np.array([fraction]))[0]
        return ((prop[:, :2, :2] @ modal[..., None])[..., 0]
                + prop[:, :2, 2:] @ inputs).reshape(-1)


class PlantAlong:
    """
    A ScheduledAxis as metrics.py sees it along one motion (duck-typed like FlexibleAxis).

    `simulate` and `state_within` are the time-varying plant's, scheduled by the motion's own
    samples or by `scheduling` (a function of the sample times giving the scheduling joint's
    (positions, velocities, accelerations)); everything after the motion (free decay,
    envelopes, modes) is the time-invariant plant at the final scheduling position `final`.
    """

    def __init__(self, plant: ScheduledAxis, final: float,
                 scheduling: Optional[Callable[[np.ndarray], Trajectory]] = None) -> None:
        """Bind the plant to the final scheduling position and the scheduling function."""
        self.plant, self.final, self.scheduling = plant, float(final), scheduling
        self._frozen = plant.at(self.final)

    def __getattr__(self, name: str) -> object:
        """Everything else: the time-invariant plant at the final position."""
        return getattr(self._frozen, name)

    def simulate(self, times: ArrayLike, positions: ArrayLike, velocities: ArrayLike,
                 accelerations: ArrayLike, x0: Optional[ArrayLike] = None,
                 keep_states: bool = False) -> SimulationResult:
        """Return the time-varying response (ScheduledAxis.simulate)."""
        scheduling = None if self.scheduling is None else self.scheduling(np.asarray(times))
        return self.plant.simulate(times, positions, velocities, accelerations, x0,
                                   keep_states, scheduling)

    def state_within(self, state: ArrayLike, h: float, s0: Tuple[float, float, float],
                     s1: Tuple[float, float, float], tau: float) -> np.ndarray:
        """State inside one interval (own-position schedules only: ValueError otherwise)."""
        if self.scheduling is not None:
            raise ValueError("the state inside an interval needs the scheduling joint's "
                             'samples: only own-position schedules give it')
        return self.plant.state_within(state, h, s0, s1, tau)


class Held:
    """
    A motion (metrics.Motion) that rests at its goal until `end_time` (s), if that is later.

    For a joint scheduled by another whose motion ends later: the simulation then covers the
    time-varying plant until the scheduling joint rests too.
    """

    def __init__(self, motion, end_time: float) -> None:
        """Wrap `motion`; its own end when `end_time` is earlier."""
        self.motion = motion
        self.start_time, self.goal = motion.start_time, motion.goal
        self.start_position = motion.start_position
        self.end_time = max(float(motion.end_time), float(end_time))

    def evaluate(self, times: ArrayLike) -> np.ndarray:
        """Rows position, velocity, acceleration, jerk at absolute times (s)."""
        return self.motion.evaluate(times)

    def event_times(self) -> np.ndarray:
        """Instants (s) where a derivative may jump: the motion's, and the hold's end."""
        return np.append(self.motion.event_times(), self.end_time)
