"""
Linear model of a flexible joint driven by its actuator, simulated exactly.

Convention (THEORY.md section 1, eq. 1 and 3 of the founding paper): the actuator position
q0(t) is what the servo tracks; the deflection is e = q_load - q0. One mode obeys

    e'' + 2 z w e' + w^2 e = -q0''

Several modes superpose, each driven by -gamma_k q0'' (participation gamma_k). The model is the
state space x' = A x + B u, e = C x, e' = C_d x with input u = q0'' (actuator acceleration).

The actuator motion is given as samples (t_k, p_k, v_k, a_k) and rebuilt between two samples by
the quintic Hermite polynomial matching position, velocity and acceleration at both ends (what a
joint_trajectory_controller does), so u is a cubic on each interval. Each interval is integrated
exactly with the matrix exponential of the system augmented by that cubic (the input seen as the
output of a chain of integrators); the exponential is cached per distinct step length.

Units: time in s, positions in the joint's unit (m or rad), frequencies in Hz.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from .limits import Mode

Sample = Tuple[float, float, float]
"""Actuator sample (position, velocity, acceleration)."""

_KEY_SCALE = 1e12
"""Step lengths are cached per picosecond: steps closer than that share one exponential."""

_POLY_ORDER = 4
"""Number of integrator states carrying the cubic input: U, U', U'', U''' (normalised time)."""


def _hermite_input_map(h: float) -> np.ndarray:
    """
    Map d = (v0, a0, p1 - p0, v1, a1) to the cubic input of the quintic Hermite step.

    Returns H (4, 5) with (U0, U1, U2, U3) = H d, where U_i = h^i u^(i)(0) are the derivatives
    of u = q0'' at the start of the step in normalised time sigma = tau / h.
    """
    # Delta = p1 - p0 - v0 h - a0 h^2 / 2, Delta_v = v1 - v0 - a0 h, Delta_a = a1 - a0.
    delta = np.array([-h, -0.5 * h * h, 1.0, 0.0, 0.0])
    delta_v = np.array([-1.0, -h, 0.0, 1.0, 0.0])
    delta_a = np.array([0.0, -1.0, 0.0, 0.0, 1.0])
    u0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
    u1 = 60.0 * delta / h ** 2 - 24.0 * delta_v / h + 3.0 * delta_a
    u2 = -360.0 * delta / h ** 2 + 168.0 * delta_v / h - 24.0 * delta_a
    u3 = 720.0 * delta / h ** 2 - 360.0 * delta_v / h + 60.0 * delta_a
    return np.vstack([u0, u1, u2, u3])


def _augmented_matrix(a: np.ndarray, b: np.ndarray, h: float) -> np.ndarray:
    """Augmented matrix times h of x' = A x + B u: x, then the cubic input in normalised time."""
    n = a.shape[0]
    mat = np.zeros((n + _POLY_ORDER, n + _POLY_ORDER))
    mat[:n, :n] = a * h
    mat[:n, n] = b * h
    for i in range(_POLY_ORDER - 1):
        mat[n + i, n + i + 1] = 1.0
    return mat


def hermite_step_matrices(a: ArrayLike, b: ArrayLike, h: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Exact step of any linear system x' = A x + B q0'' over one quintic Hermite interval.

    Returns (Phi (n, n), G (n, 5)) with x(t + h) = Phi x(t) + G (v0, a0, p1 - p0, v1, a1).
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    full = expm(_augmented_matrix(a, np.asarray(b, dtype=float).reshape(n), h))
    return (np.ascontiguousarray(full[:n, :n]),
            np.ascontiguousarray(full[:n, n:] @ _hermite_input_map(h)))


def _step_data(s0: Sample, s1: Sample) -> np.ndarray:
    """Vector d = (v0, a0, p1 - p0, v1, a1) of one interval."""
    return np.array([s0[1], s0[2], s1[0] - s0[0], s1[1], s1[2]], dtype=float)


@dataclass(frozen=True)
class SimulationResult:
    """
    Deflection e (unit of position) and its rate e' (unit/s) at the sample times (s).

    `state` is the final state; `states` (n, order) holds every state when asked for.
    """

    times: np.ndarray
    deflection: np.ndarray
    deflection_rate: np.ndarray
    state: np.ndarray
    states: Optional[np.ndarray] = None


class FlexibleAxis:
    """
    Flexible joint x' = A x + B q0'', e = C x, e' = C_d x, with underdamped modes only.

    Build it with `from_modes` or `from_mass_chain`; the generic constructor takes the matrices
    and finds the modes from the eigenvalues of A (all must come in complex pairs).
    """

    def __init__(self, a: ArrayLike, b: ArrayLike, c: ArrayLike, c_rate: ArrayLike,
                 cache_size: int = 256) -> None:
        """Store the state-space matrices (A (n, n), B (n,), C (n,), C_d (n,))."""
        self._a = np.array(a, dtype=float)
        n = self._a.shape[0]
        if self._a.shape != (n, n) or n == 0 or n % 2:
            raise ValueError(f'A must be square with an even, non-zero order, got {self._a.shape}')
        self._b = np.array(b, dtype=float).reshape(n)
        self._c = np.array(c, dtype=float).reshape(n)
        self._c_rate = np.array(c_rate, dtype=float).reshape(n)
        for name, matrix in (('A', self._a), ('B', self._b), ('C', self._c),
                             ('C_d', self._c_rate)):
            if not np.all(np.isfinite(matrix)):
                raise ValueError(f'{name} must be finite')
        self._cache: 'OrderedDict[int, Tuple[np.ndarray, np.ndarray]]' = OrderedDict()
        self._cache_size = max(1, int(cache_size))
        self._init_modal_from_eigen()

    # ----------------------------------------------------------------- construction
    def _init_modal_from_eigen(self) -> None:
        """Modal projection from the eigendecomposition of A (complex pairs only)."""
        lam, vec = np.linalg.eig(self._a)
        scale = max(1.0, float(np.max(np.abs(lam))))
        upper = np.flatnonzero(lam.imag > 1e-9 * scale)
        if 2 * len(upper) != len(lam):
            raise ValueError('every mode must be underdamped (complex eigenvalue pairs); '
                             f'eigenvalues are {lam}')
        inv = np.linalg.inv(vec)
        upper = upper[np.argsort(np.abs(lam[upper]), kind='stable')]
        lam_k = lam[upper]
        c_v = self._c @ vec[:, upper]                      # tip share of each eigenvector
        w_rows = inv[upper, :]
        rows_e = 2.0 * np.real(c_v[:, None] * w_rows)
        rows_rate = 2.0 * np.real((c_v * lam_k)[:, None] * w_rows)
        residue = c_v * (w_rows @ self._b)
        decay = -lam_k.real
        decay[np.abs(decay) <= 1e-12 * np.abs(lam_k)] = 0.0     # undamped up to round-off
        self._set_modal(decay=decay, damped=lam_k.imag,
                        projection=np.stack([rows_e, rows_rate], axis=1),
                        participation=2.0 * np.real(residue * np.conj(lam_k)))

    def _set_modal(self, decay: np.ndarray, damped: np.ndarray, projection: np.ndarray,
                   participation: np.ndarray) -> None:
        """Store per-mode decay s (1/s), damped frequency wd (rad/s), projection (K, 2, n)."""
        if np.any(decay < -1e-9 * np.hypot(decay, damped)):
            raise ValueError('the axis is unstable (an eigenvalue has a positive real part)')
        self._decay = np.maximum(np.asarray(decay, dtype=float), 0.0)
        self._damped = np.asarray(damped, dtype=float)
        self._projection = np.asarray(projection, dtype=float)
        self._participation = np.asarray(participation, dtype=float)
        omega = np.hypot(self._decay, self._damped)
        self._modes = tuple(Mode(w / (2.0 * math.pi), min(s / w, 1.0 - 1e-15))
                            for s, w in zip(self._decay, omega))

    @classmethod
    def from_modes(cls, modes: Sequence[Mode],
                   participation: Optional[Sequence[float]] = None) -> 'FlexibleAxis':
        """
        Modal superposition: e = sum_k e_k, e_k'' + 2 z w e_k' + w^2 e_k = -gamma_k q0''.

        State (e_1, e_1', e_2, e_2', ...), modes sorted by frequency (participation follows).
        `participation` gamma_k is dimensionless, 1 for every mode by default.
        """
        modes = tuple(modes)
        if not modes:
            raise ValueError('at least one mode is needed')
        for mode in modes:
            if not isinstance(mode, Mode):
                raise TypeError(f'modes must be Mode instances, got {mode!r}')
        gamma = (np.ones(len(modes)) if participation is None
                 else np.array(participation, dtype=float).reshape(-1))
        if len(gamma) != len(modes) or not np.all(np.isfinite(gamma)):
            raise ValueError(f'participation must hold {len(modes)} finite numbers')
        order = sorted(range(len(modes)), key=lambda i: modes[i].frequency_hz)
        modes = tuple(modes[i] for i in order)
        gamma = gamma[order]
        n = 2 * len(modes)
        a = np.zeros((n, n))
        b = np.zeros(n)
        c = np.zeros(n)
        c_rate = np.zeros(n)
        projection = np.zeros((len(modes), 2, n))
        for k, mode in enumerate(modes):
            i = 2 * k
            a[i, i + 1] = 1.0
            a[i + 1, i] = -mode.omega ** 2
            a[i + 1, i + 1] = -2.0 * mode.decay_rate
            b[i + 1] = -gamma[k]
            c[i] = 1.0
            c_rate[i + 1] = 1.0
            projection[k, 0, i] = 1.0
            projection[k, 1, i + 1] = 1.0
        axis = cls.__new__(cls)
        axis._a, axis._b, axis._c, axis._c_rate = a, b, c, c_rate
        axis._cache = OrderedDict()
        axis._cache_size = 256
        axis._set_modal(decay=np.array([m.decay_rate for m in modes]),
                        damped=np.array([m.damped_omega for m in modes]),
                        projection=projection, participation=gamma)
        axis._modes = modes
        return axis

    @classmethod
    def from_mass_chain(cls, masses: Sequence[float], stiffnesses: Sequence[float],
                        dampings: Sequence[float]) -> 'FlexibleAxis':
        """
        Chain of eq. 1: the actuator (mass 0, position q0) then masses m_1..m_n in series.

        Mass i is tied to mass i-1 by a spring k_i (N/m) and a damper d_i (N s/m); the three
        sequences hold m_1..m_n (kg), k_1..k_n, d_1..d_n (the actuator's own mass is irrelevant:
        its motion is imposed). Written in e_i = q_i - q0: M e'' + D e' + K e = -M 1 q0''.
        The output deflection is the last mass minus the actuator, e_n.
        """
        m = np.array(masses, dtype=float).reshape(-1)
        k = np.array(stiffnesses, dtype=float).reshape(-1)
        d = np.array(dampings, dtype=float).reshape(-1)
        n = len(m)
        if n == 0 or len(k) != n or len(d) != n:
            raise ValueError('masses, stiffnesses and dampings need the same, non-zero length')
        if not (np.all(np.isfinite(m)) and np.all(m > 0) and np.all(np.isfinite(k))
                and np.all(k > 0) and np.all(np.isfinite(d)) and np.all(d >= 0)):
            raise ValueError('masses and stiffnesses must be > 0, dampings >= 0, all finite')
        stiff = _chain_matrix(k)
        damp = _chain_matrix(d)
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -stiff / m[:, None]
        a[n:, n:] = -damp / m[:, None]
        b = np.concatenate([np.zeros(n), -np.ones(n)])
        c = np.zeros(2 * n)
        c[n - 1] = 1.0
        c_rate = np.zeros(2 * n)
        c_rate[2 * n - 1] = 1.0
        return cls(a, b, c, c_rate)

    # ----------------------------------------------------------------- properties
    @property
    def a(self) -> np.ndarray:
        """State matrix A (n, n), 1/s units per state."""
        return self._a.copy()

    @property
    def b(self) -> np.ndarray:
        """Input vector B (n,): input is the actuator acceleration q0''."""
        return self._b.copy()

    @property
    def c(self) -> np.ndarray:
        """Output row C (n,): e = C x."""
        return self._c.copy()

    @property
    def c_rate(self) -> np.ndarray:
        """Output row C_d (n,): e' = C_d x."""
        return self._c_rate.copy()

    @property
    def order(self) -> int:
        """Return the number of states n (twice the number of modes)."""
        return self._a.shape[0]

    @property
    def modes(self) -> Tuple[Mode, ...]:
        """Modes (natural frequency Hz, damping ratio) from the eigenvalues, by frequency."""
        return self._modes

    @property
    def participation(self) -> np.ndarray:
        """
        Participation gamma_k of each mode in the deflection (same order as `modes`).

        `from_modes(axis.modes, axis.participation)` reproduces the response exactly for a
        classically damped chain (undamped, or D proportional to M and K); otherwise each
        mode keeps its static gain only.
        """
        return self._participation.copy()

    @property
    def decay_rates(self) -> np.ndarray:
        """Envelope decay rates s_k = z_k w_k (1/s) of the modes."""
        return self._decay.copy()

    @property
    def damped_omegas(self) -> np.ndarray:
        """Damped angular frequencies wd_k (rad/s) of the modes."""
        return self._damped.copy()

    @property
    def c_acceleration(self) -> Tuple[np.ndarray, float]:
        """
        Output row C_dd (n,) and feedthrough D_dd of e'' = C_dd x + D_dd q0'' (exact).

        From e' = C_d x and x' = A x + B q0'': C_dd = C_d A, D_dd = C_d B (-sum of the
        participations for the modal form, -1 for a mass chain).
        """
        return self._c_rate @ self._a, float(self._c_rate @ self._b)

    def zero_state(self) -> np.ndarray:
        """State at rest with no deflection."""
        return np.zeros(self.order)

    def deflection(self, state: ArrayLike) -> np.ndarray:
        """Deflection e = C x of one state (n,) or of many (m, n)."""
        return np.asarray(state, dtype=float) @ self._c

    def deflection_rate(self, state: ArrayLike) -> np.ndarray:
        """Deflection rate e' = C_d x (unit/s) of one state or of many."""
        return np.asarray(state, dtype=float) @ self._c_rate

    def deflection_acceleration(self, state: ArrayLike,
                                actuator_acceleration: ArrayLike) -> np.ndarray:
        """
        Deflection acceleration e'' (unit/s^2) of one state (n,) or many (m, n), exact.

        `actuator_acceleration` is q0'' at the same instant(s); the load's acceleration is
        q1'' = q0'' + e''.
        """
        row, feedthrough = self.c_acceleration
        return (np.asarray(state, dtype=float) @ row
                + feedthrough * np.asarray(actuator_acceleration, dtype=float))

    # ----------------------------------------------------------------- exact step
    def _augmented(self, h: float) -> np.ndarray:
        """Augmented matrix times h: x, then the cubic input in normalised time."""
        return _augmented_matrix(self._a, self._b, h)

    def step_matrices(self, h: float) -> Tuple[np.ndarray, np.ndarray]:
        """
        (Phi (n, n), G (n, 5)) with x(t + h) = Phi x(t) + G (v0, a0, p1 - p0, v1, a1).

        Exact for the quintic Hermite actuator motion over a step of h seconds; cached.
        """
        h = float(h)
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f'step must be finite and > 0, got {h!r}')
        key = int(round(h * _KEY_SCALE))
        cached = self._cache.get(key)
        if cached is not None:
            self._cache.move_to_end(key)
            return cached
        phi, gain = hermite_step_matrices(self._a, self._b, h)
        if key > 0:
            self._cache[key] = (phi, gain)
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return phi, gain

    def step(self, state: ArrayLike, h: float, s0: Sample, s1: Sample) -> np.ndarray:
        """State after one interval of h s from actuator sample s0 to s1 (p, v, a)."""
        phi, gain = self.step_matrices(h)
        return phi @ np.asarray(state, dtype=float) + gain @ _step_data(s0, s1)

    def state_within(self, state: ArrayLike, h: float, s0: Sample, s1: Sample,
                     tau: float) -> np.ndarray:
        """State at tau in [0, h] s inside the Hermite interval s0 -> s1 of length h (exact)."""
        h = float(h)
        if not h > 0.0:
            raise ValueError(f'step must be > 0, got {h!r}')
        n = self.order
        cubic = _hermite_input_map(h) @ _step_data(s0, s1)
        full = expm(self._augmented(h) * (float(tau) / h))
        return full[:n, :n] @ np.asarray(state, dtype=float) + full[:n, n:] @ cubic

    # ----------------------------------------------------------------- simulation
    def simulate(self, times: ArrayLike, positions: ArrayLike, velocities: ArrayLike,
                 accelerations: ArrayLike, x0: Optional[ArrayLike] = None,
                 keep_states: bool = False) -> SimulationResult:
        """
        Exact response to the actuator samples (s, unit, unit/s, unit/s^2).

        Times must be strictly increasing (any spacing); `x0` is the state at times[0]
        (at rest by default).
        """
        t = np.asarray(times, dtype=float).reshape(-1)
        p = np.asarray(positions, dtype=float).reshape(-1)
        v = np.asarray(velocities, dtype=float).reshape(-1)
        acc = np.asarray(accelerations, dtype=float).reshape(-1)
        if not (len(t) == len(p) == len(v) == len(acc)) or len(t) == 0:
            raise ValueError('times, positions, velocities and accelerations need one, '
                             'equal, non-zero length')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(v))
                and np.all(np.isfinite(acc))):
            raise ValueError('samples must be finite')
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            raise ValueError('times must be strictly increasing')
        x = self.zero_state() if x0 is None else np.array(x0, dtype=float).reshape(self.order)
        states = np.empty((len(t), self.order))
        states[0] = x
        if len(steps):
            data = np.column_stack([v[:-1], acc[:-1], p[1:] - p[:-1], v[1:], acc[1:]])
            keys = np.rint(steps * _KEY_SCALE).astype(np.int64)
            unique, first, index = np.unique(keys, return_index=True, return_inverse=True)
            # The steps of each length, grouped by one stable sort (linear in the steps even
            # when every length differs, as on a jittered time grid).
            order = np.argsort(index, kind='stable')
            bounds = np.searchsorted(index[order], np.arange(len(unique) + 1))
            phis = []
            forcing = np.empty((len(steps), self.order))
            for j, start in enumerate(first):
                phi, gain = self.step_matrices(steps[start])
                phis.append(phi)
                rows = order[bounds[j]:bounds[j + 1]]
                forcing[rows] = data[rows] @ gain.T
            if len(unique) == 1:
                phi = phis[0]
                for i in range(len(steps)):
                    x = phi @ x + forcing[i]
                    states[i + 1] = x
            else:
                for i in range(len(steps)):
                    x = phis[index[i]] @ x + forcing[i]
                    states[i + 1] = x
        return SimulationResult(times=t, deflection=states @ self._c,
                                deflection_rate=states @ self._c_rate, state=x.copy(),
                                states=states if keep_states else None)

    def streaming(self, x0: Optional[ArrayLike] = None) -> 'StreamingSimulator':
        """Return a streaming simulator of this axis starting at `x0` (at rest by default)."""
        return StreamingSimulator(self, x0)

    # ----------------------------------------------------------------- modal view
    def mode_states(self, state: ArrayLike) -> np.ndarray:
        """Per mode (e_k, e_k'): its share of the deflection and of its rate, shape (K, 2)."""
        return self._projection @ np.asarray(state, dtype=float)

    def residual_envelope(self, state: ArrayLike) -> np.ndarray:
        """Per mode the exact free-vibration envelope R_k = sqrt(e^2 + ((e' + s e)/wd)^2)."""
        ms = self.mode_states(state)
        e, rate = ms[..., 0], ms[..., 1]
        return np.hypot(e, (rate + self._decay * e) / self._damped)

    def free_decay_bound(self, state: ArrayLike, dt: ArrayLike) -> np.ndarray:
        """Upper bound sum_k R_k e^{-s_k dt} on |e| dt s after the input stopped (q0'' = 0)."""
        env = self.residual_envelope(state)
        dt = np.asarray(dt, dtype=float)
        return np.sum(env * np.exp(-np.multiply.outer(dt, self._decay)), axis=-1)

    def free_response(self, state: ArrayLike, dt: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
        """Exact (e, e') dt s after `state` with the actuator at rest (closed form)."""
        ms = self.mode_states(state)
        e0, rate0 = ms[:, 0], ms[:, 1]
        s, wd = self._decay, self._damped
        b = (rate0 + s * e0) / wd
        tau = np.asarray(dt, dtype=float)
        arg = np.multiply.outer(tau, wd)
        decay = np.exp(-np.multiply.outer(tau, s))
        cos, sin = np.cos(arg), np.sin(arg)
        e = np.sum(decay * (e0 * cos + b * sin), axis=-1)
        rate = np.sum(decay * (rate0 * cos - (s * b + wd * e0) * sin), axis=-1)
        return e, rate


def _chain_matrix(k: np.ndarray) -> np.ndarray:
    """Tridiagonal matrix of a chain fixed at its base: springs (or dampers) k_1..k_n."""
    n = len(k)
    mat = np.zeros((n, n))
    for i in range(n):
        mat[i, i] += k[i]
        if i > 0:
            mat[i, i - 1] -= k[i]
            mat[i - 1, i] -= k[i]
            mat[i - 1, i - 1] += k[i]
    return mat


class StreamingSimulator:
    """
    Exact simulation fed one actuator sample at a time (same step as `simulate`).

    One fused product per step: [x; e] <- [[Phi, G]; [C Phi, C G]] [x; d]; the matrices of
    the last step length are kept at hand (steps within 0.5 ps of it reuse them).
    """

    def __init__(self, axis: FlexibleAxis, x0: Optional[ArrayLike] = None) -> None:
        """Start at `x0` (at rest by default) with no previous sample."""
        self._axis = axis
        self._n = axis.order
        self._h: float = -1.0
        self._fused = np.zeros((self._n + 1, self._n + 5))
        self._out = np.zeros(self._n + 1)
        self.reset(x0)

    def reset(self, x0: Optional[ArrayLike] = None) -> None:
        """Set the state to `x0` (default: at rest) and forget the last sample."""
        self._z = np.zeros(self._n + 5)
        if x0 is not None:
            self._z[:self._n] = np.array(x0, dtype=float).reshape(self._n)
        self._time: Optional[float] = None
        self._sample: Optional[Sample] = None

    @property
    def axis(self) -> FlexibleAxis:
        """Return the simulated axis."""
        return self._axis

    @property
    def state(self) -> np.ndarray:
        """Return the current state x."""
        return self._z[:self._n].copy()

    @property
    def time(self) -> Optional[float]:
        """Time (s) of the last sample, None before the first."""
        return self._time

    @property
    def deflection(self) -> float:
        """Return the current deflection e (unit of position)."""
        return float(self._axis._c @ self._z[:self._n])

    @property
    def deflection_rate(self) -> float:
        """Return the current deflection rate e' (unit/s)."""
        return float(self._axis._c_rate @ self._z[:self._n])

    def _load(self, h: float) -> None:
        """Fill the fused matrix for a step of h s."""
        phi, gain = self._axis.step_matrices(h)
        n = self._n
        self._fused[:n, :n] = phi
        self._fused[:n, n:] = gain
        self._fused[n, :] = self._axis._c @ self._fused[:n, :]
        self._h = h

    def advance(self, t0: float, s0: Sample, t1: float, s1: Sample) -> float:
        """Integrate from sample s0 at t0 to s1 at t1 (s; (p, v, a)); return e at t1."""
        h = t1 - t0
        if not abs(h - self._h) <= 0.5 / _KEY_SCALE:
            self._load(h)
        z = self._z
        n = self._n
        z[n:] = (s0[1], s0[2], s1[0] - s0[0], s1[1], s1[2])
        out = self._out
        np.dot(self._fused, z, out=out)
        z[:n] = out[:n]
        self._time = t1
        self._sample = s1
        return out.item(n)

    def push(self, time: float, position: float, velocity: float,
             acceleration: float) -> float:
        """Feed the next sample; the first one only sets the start. Return e at `time`."""
        sample = (position, velocity, acceleration)
        if self._time is None:
            self._time = float(time)
            self._sample = sample
            return self.deflection
        return self.advance(self._time, self._sample, time, sample)
