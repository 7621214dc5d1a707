"""
flexible_axis_sim: the plant. Actuator setpoints in, the simulated flexible joints out.

Topics (names relative to the node's namespace):
  joint_trajectory  trajectory_msgs/JointTrajectory in: actuator setpoints, any number of points
                    per message (the trajectory_generator's one-point stream, or a whole planned
                    trajectory); every message names every joint of joint_names, in any order
  ~/deflection      sensor_msgs/JointState out: position = deflection e = load - actuator (the
                    joint's unit), velocity = e' (unit/s)
  joint_states      sensor_msgs/JointState out: actuator position and velocity
  ~/load_state      sensor_msgs/JointState out: load position (actuator + e) and velocity
  ~/load_acceleration
                    sensor_msgs/JointState out: position = the load's acceleration
                    q1'' = q0'' + e'' of each joint (joint unit/s^2; velocity and effort
                    empty): what an accelerometer or IMU on the link measures, expressed in
                    the joint's coordinate (a linear accelerometer at radius r reads r q1''
                    tangentially). A JointState, and not a sensor_msgs/Imu, because the
                    signal is one scalar per joint in the joint's unit, like the deflection:
                    tools read both the same way (`vibration-shaping identify --topic
                    /flexible_axis_sim/load_acceleration --signal acceleration`).

Actuator motion. Each point is placed at header.stamp + time_from_start (a zero header.stamp
means the arrival time, as for a joint_trajectory_controller), never at its arrival time. Between
two points the actuator follows what a joint_trajectory_controller interpolates:
  - quintic when both points give positions, velocities and accelerations;
  - cubic when both give positions and velocities (the acceleration jumps at the points);
  - linear otherwise (the velocity jumps at the points: the plant receives the matching velocity
    impulse, exactly as an ideal actuator would transmit it).
Every joint's plant (core FlexibleAxis, from its modes or from its mass chain) is simulated
exactly for that motion: the core's exact step (FlexibleAxis.step_matrices, the one the core
StreamingSimulator takes), for all the joints at once (PlantBank); only rounding errors remain.
A joint whose modes follow a frequency schedule (joints.<name>.frequency_scale_*: the
frequencies move with its own or another joint's position) is a core ScheduledAxis, stepped
by its time-varying integrator (ScheduledAxis.step: error at most SIM_RTOL of the state scale
per step, parameters.py) along the simulated actuator positions of the scheduling joint; each
such step costs about 0.4 ms (one batch of three Magnus exponentials), against microseconds
for the exact steps.
Each step ends at a setpoint or at an output instant; its length is an exact difference of
integer nanoseconds. A step of a new length costs one matrix exponential (about 0.1 ms here):
a jittered 500 Hz stream and a 1 kHz output need two per setpoint, a stream on the output grid
none. Measured with the trajectory_generator at 500 Hz, 4 joints, rate_hz 1000: the node takes
a third to a half of one core of this 2-core VM (about 13 % of it is the 1 kHz timer alone).

Timing and latency. The state at an instant t is only known exactly once the setpoint after t
has arrived, so the node runs a little behind the clock: on every tick (rate_hz) it publishes the
states of the instants k / rate_hz (stamps on a fixed grid) that are not later than
now - delay_s and not later than the latest setpoint. While setpoints arrive in time, the
published state is delay_s old (default 10 ms: five periods of a 500 Hz setpoint stream) plus
less than one output period, and one state is published per tick; header.stamp is always the
instant whose state the message carries. Late setpoints stall the output, which then catches up
(at most MAX_BURST states per tick); once the backlog exceeds MAX_BACKLOG_S, all but the latest
MAX_BURST instants of it are skipped.

Load acceleration. q1'' = q0'' + e'' with e'' = C_d A x + C_d B q0'' (core
FlexibleAxis.c_acceleration), from the exact state and the actuator acceleration of the
interpolated setpoints at that instant: exact, never a difference of velocities. Where the
actuator acceleration jumps (cubic or linear interpolation, a stop after a gap), it is the value
of the segment that ends at that instant (a linear segment's velocity impulses are not in it).

Measurement noise. `measurement_noise` (joint unit) and `acceleration_noise` (joint unit/s^2)
are the standard deviations of white Gaussian noise added to the published deflection
(~/deflection position) and load acceleration (~/load_acceleration position), one independent
draw per joint and message, from generators seeded by `noise_seed` (one stream each: the same
seed and setpoints give the same noise). The simulation itself, the deflection rate, the
actuator and load states stay exact. Both default to 0 (no noise).

Gaps. When no setpoint arrives for gap_timeout_s past the latest one, the actuator is taken to
rest at the latest setpoint's position from that setpoint's instant on; had it been moving, it
stops dead there (the load keeps its velocity: an honest worst case) and the node keeps
publishing the free vibration. A gap shorter than gap_timeout_s is bridged by the interpolation
between its two points (the output stalls meanwhile). The first setpoint after a rest is
reached from the rest by the same interpolation, starting at the last published instant (a
publisher that restarts elsewhere makes the actuator get there in about delay_s: a violent but
finite transient). The plant starts undeflected at the very first setpoint; nothing is published
before it.

Dropped setpoints (throttled warning, counted in `drops`): a message with unknown, missing or
duplicated joints or no points; a point whose positions/velocities/accelerations do not have one
entry per joint, with a non-finite value, with accelerations but no velocities, or whose time
does not increase within its message (these drop the whole message); a point not later than the
latest accepted point or than the simulated instant (dropped alone). Should a state ever turn
non-finite (absurd setpoints; values beyond MAX_ABS_VALUE are refused), that joint's plant
restarts undeflected with an error message.

Parameters: see parameters.py (declare_sim_parameters). Changing a joint's modes or chain with
set_parameters restarts that joint's plant undeflected (do it while the joint rests).
"""
from __future__ import annotations

from collections import deque, OrderedDict
from dataclasses import dataclass
import os
import sys

if 'OPENBLAS_NUM_THREADS' not in os.environ:
    # Before numpy loads (true for the executable): BLAS threads make the many small matrix
    # exponentials of this node up to ten times slower on a small, shared machine.
    os.environ['OPENBLAS_NUM_THREADS'] = '1'
from typing import Deque, Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from vibration_shaping_ros.core.flexible_axis import FlexibleAxis
from vibration_shaping_ros.core.hermite import COEFFICIENTS, CUBIC, LINEAR, QUINTIC
from vibration_shaping_ros.core.schedule import FrequencySchedule
from vibration_shaping_ros.core.scheduled_axis import ScheduledAxis
from vibration_shaping_ros.nodes.parameters import (
    declare_sim_parameters,
    ParameterError,
    ParameterGuard,
    sim_config_from_node,
    sim_config_from_values,
    sim_parameter_names,
    SimConfig,
)
from vibration_shaping_ros.nodes.runtime import run_node, stamp_to_ns

NODE_NAME = 'flexible_axis_sim'
MAX_BURST = 100
"""Most states published in one tick while catching up."""
MAX_BACKLOG_S = 2.0
"""A backlog longer than this (s) is skipped, but for its latest MAX_BURST instants."""
DROP_LOG_THROTTLE = 1.0  # s
QUEUE_DEPTH = 100  # published states: a catch-up burst is at most MAX_BURST
SETPOINT_QUEUE_DEPTH = 1000  # received setpoints: 2 s of a 500 Hz stream, should we lag
MAX_ABS_VALUE = 1e9
"""Largest |position|, |velocity|, |acceleration| accepted in a setpoint (joint units)."""

_NS = 1_000_000_000
_FUSED_CACHE = 16  # step lengths whose fused step matrix is kept

Plant = Union[FlexibleAxis, ScheduledAxis]
"""A joint's plant: time-invariant, or with modes following a frequency schedule."""


# ---------------------------------------------------------------------------------------------
# setpoints and the actuator motion between them


@dataclass(frozen=True)
class Setpoint:
    """One trajectory point in the simulator's joint order, at an absolute time (ns)."""

    time_ns: int
    positions: np.ndarray
    velocities: Optional[np.ndarray] = None
    accelerations: Optional[np.ndarray] = None

    @property
    def order(self) -> int:
        """QUINTIC, CUBIC or LINEAR: what the point gives."""
        if self.velocities is None:
            return LINEAR
        return CUBIC if self.accelerations is None else QUINTIC


class Sample(NamedTuple):
    """Actuator positions, velocities, accelerations of every joint at one instant."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray


class Segment:
    """
    Actuator motion of every joint between two setpoints (joint_trajectory_controller style).

    A polynomial in normalised time s = (t - t0) / (t1 - t0); the samples at both ends are kept
    exactly (the given values wherever the points give them).
    """

    def __init__(self, start: Setpoint, end: Setpoint) -> None:
        self.t0, self.t1 = start.time_ns, end.time_ns
        if not self.t1 > self.t0:
            raise ValueError('a segment needs a later end point')
        h = (self.t1 - self.t0) / _NS
        self.order = min(start.order, end.order)
        p0, p1 = start.positions, end.positions
        delta = p1 - p0
        coefficients = np.zeros((6, len(p0)))
        coefficients[0] = p0
        zero = np.zeros_like(p0)
        if self.order == QUINTIC:
            v0, v1 = start.velocities, end.velocities
            a0, a1 = start.accelerations, end.accelerations
            data = np.array([delta, v0 * h, a0 * (h * h), v1 * h, a1 * (h * h)])
            coefficients[1:] = COEFFICIENTS[QUINTIC] @ data
        elif self.order == CUBIC:
            v0, v1 = start.velocities, end.velocities
            data = np.array([delta, v0 * h, zero, v1 * h, zero])
            coefficients[1:] = COEFFICIENTS[CUBIC] @ data
            a0 = 2.0 * coefficients[2] / (h * h)
            a1 = (2.0 * coefficients[2] + 6.0 * coefficients[3]) / (h * h)
        else:
            v0 = v1 = delta / h
            a0 = a1 = zero
            coefficients[1] = delta
        self._c = coefficients  # (6, joints)
        self._scale = np.array([[1.0], [1.0 / h], [1.0 / (h * h)]])
        self.start = Sample(p0, v0, a0)
        self.end = Sample(p1, v1, a1)

    def sample(self, time_ns: int) -> Sample:
        """Return positions, velocities, accelerations at `time_ns` (t0 <= time_ns <= t1)."""
        s = (time_ns - self.t0) / (self.t1 - self.t0)
        s2 = s * s
        s3 = s2 * s
        powers = np.array([[1.0, s, s2, s3, s2 * s2, s3 * s2],
                           [0.0, 1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s2 * s2],
                           [0.0, 0.0, 2.0, 6.0 * s, 12.0 * s2, 20.0 * s3]])
        p, v, a = (powers @ self._c) * self._scale
        return Sample(p, v, a)


class PlantBank:
    """
    Every joint's plant as one block-diagonal core FlexibleAxis, stepped exactly all at once.

    The core's exact step of the block-diagonal system (FlexibleAxis.step_matrices: the matrix
    exponential of the system augmented with the polynomial input) holds each joint's own Phi
    and G in that joint's rows, because the map from the step data (v0, a0, p1 - p0, v1, a1) to
    the input polynomial is the same for every joint. So x_j <- Phi_j x_j + G_j d_j is the core
    StreamingSimulator step of joint j, for one matrix exponential per distinct step length for
    all the joints instead of one per joint (setpoint stamps jitter: most steps are distinct).
    """

    def __init__(self, plants: Sequence[Optional[Plant]],
                 scheduling: Optional[Sequence[int]] = None) -> None:
        """
        Lay out the plants; `scheduling[j]` is the joint whose position schedules joint j's.

        A ScheduledAxis takes its base modes' rows in the block-diagonal system (the same
        state layout) and is stepped on its own after each fused step.
        """
        self._plants = list(plants)
        self._scheduling = list(range(len(self._plants)) if scheduling is None else scheduling)
        self._scheduled = [joint for joint, plant in enumerate(self._plants)
                           if isinstance(plant, ScheduledAxis)]
        count = len(self._plants)
        sizes = [0 if plant is None else plant.order for plant in self._plants]
        offsets = np.cumsum([0] + sizes)
        self._slices = [slice(int(offsets[j]), int(offsets[j + 1])) for j in range(count)]
        n = int(offsets[-1])
        self._x = np.zeros(n)
        self._b = np.zeros(n)
        self._c = np.zeros((count, n))
        self._c_rate = np.zeros((count, n))
        self._c_acceleration = np.zeros((count, n))
        self._feedthrough = np.zeros(count)  # of q0'' into each joint's e''
        self._rows = np.zeros(n, dtype=int)
        self._axis: Optional[FlexibleAxis] = None
        self._fused: 'OrderedDict[float, np.ndarray]' = OrderedDict()
        self._z = np.zeros(n + 5 * count)
        self.resets = 0
        if n == 0:
            return
        a = np.zeros((n, n))
        for joint, plant in enumerate(self._plants):
            if plant is None:
                continue
            if isinstance(plant, ScheduledAxis):
                plant = plant.at(float(plant.schedule.positions[0]))
            rows = self._slices[joint]
            a[rows, rows] = plant.a
            self._b[rows] = plant.b
            self._c[joint, rows] = plant.c
            self._c_rate[joint, rows] = plant.c_rate
            self._c_acceleration[joint, rows], self._feedthrough[joint] = plant.c_acceleration
            self._rows[rows] = joint
        self._axis = FlexibleAxis(a, self._b, self._c.sum(axis=0), self._c_rate.sum(axis=0))

    @property
    def scheduling(self) -> List[int]:
        """Return the joint whose position schedules each joint's modes (its own if none)."""
        return list(self._scheduling)

    @property
    def plants(self) -> List[Optional[Plant]]:
        """Return the plant of each joint (None for a rigid joint)."""
        return list(self._plants)

    def state(self, joint: int) -> Optional[np.ndarray]:
        """Return the state vector of `joint`'s plant (None for a rigid joint)."""
        if self._plants[joint] is None:
            return None
        return self._x[self._slices[joint]].copy()

    def set_state(self, joint: int, state: Optional[np.ndarray] = None) -> None:
        """Set `joint`'s plant state (undeflected at rest by default)."""
        rows = self._slices[joint]
        self._x[rows] = 0.0 if state is None else state

    def step(self, h: float, s0: 'Sample', s1: 'Sample') -> None:
        """Advance every joint by h s of the polynomial motion from sample s0 to s1."""
        if self._axis is None:
            return
        fused = self._fused.get(h)
        if fused is None:
            fused = self._fuse(h)
        else:
            self._fused.move_to_end(h)
        z = self._z
        n = len(self._x)
        z[:n] = self._x
        z[n:] = np.concatenate([s0.v, s0.a, s1.p - s0.p, s1.v, s1.a])
        before = self._x
        self._x = fused @ z
        for joint in self._scheduled:
            rows, other = self._slices[joint], self._scheduling[joint]
            self._x[rows] = self._plants[joint].step(
                before[rows], h, (s0.p[joint], s0.v[joint], s0.a[joint]),
                (s1.p[joint], s1.v[joint], s1.a[joint]),
                ((s0.p[other], s0.v[other], s0.a[other]),
                 (s1.p[other], s1.v[other], s1.a[other])))
        if not np.all(np.isfinite(self._x)):
            self._restart_non_finite()

    def _fuse(self, h: float) -> np.ndarray:
        """[Phi | G] of a step of h s, G (n, 5 joints) taking the step data of every joint."""
        phi, gain = self._axis.step_matrices(h)
        n, count = len(self._x), len(self._plants)
        fused = np.zeros((n, n + 5 * count))
        fused[:, :n] = phi
        rows = np.arange(n)
        for k in range(5):
            fused[rows, n + k * count + self._rows] = gain[:, k]
        self._fused[h] = fused
        if len(self._fused) > _FUSED_CACHE:
            self._fused.popitem(last=False)
        return fused

    def _restart_non_finite(self) -> None:
        """Restart undeflected each joint whose state is not finite (absurd setpoints)."""
        for joint, rows in enumerate(self._slices):
            if not np.all(np.isfinite(self._x[rows])):
                self._x[rows] = 0.0
                self.resets += 1

    def impulse(self, jump: np.ndarray) -> None:
        """Apply an instantaneous change `jump` of each joint's actuator velocity (x += B jump)."""
        if self._axis is not None:
            self._x += self._b * jump[self._rows]
            if not np.all(np.isfinite(self._x)):
                self._restart_non_finite()

    def deflections(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the deflection e and its rate e' of every joint (0 for a rigid joint)."""
        return self._c @ self._x, self._c_rate @ self._x

    def load_accelerations(self, actuator_accelerations: np.ndarray,
                           positions: np.ndarray) -> np.ndarray:
        """
        Return each joint's load acceleration q1'' = q0'' + e'' (exact, core FlexibleAxis).

        `actuator_accelerations` and `positions` are q0'' and q0 of every joint at the
        instant of the current state (a scheduled joint's e'' uses the modes there).
        """
        result = (actuator_accelerations * (1.0 + self._feedthrough)
                  + self._c_acceleration @ self._x)
        for joint in self._scheduled:
            plant = self._plants[joint]
            frozen = plant.at(float(positions[self._scheduling[joint]]))
            rows = self._slices[joint]
            result[joint] = actuator_accelerations[joint] + frozen.deflection_acceleration(
                self._x[rows], actuator_accelerations[joint])
        return result


class Output(NamedTuple):
    """The state of one instant: actuator p, v, deflection e, e', load acceleration per joint."""

    time_ns: int
    positions: np.ndarray
    velocities: np.ndarray
    deflections: np.ndarray
    deflection_rates: np.ndarray
    load_accelerations: np.ndarray


class PlantStream:
    """
    The simulator without ROS: setpoints in (`add`), exact states on the output grid out (`tick`).

    Times are integer nanoseconds (absolute, as in message stamps); every step length is the
    exact difference of two of them. See the module docstring for the policy.
    """

    def __init__(self, plants: Sequence[Optional[Plant]], period_ns: int, delay_ns: int,
                 gap_ns: int, max_burst: int = MAX_BURST,
                 max_backlog_ns: int = int(MAX_BACKLOG_S * _NS),
                 scheduling: Optional[Sequence[int]] = None) -> None:
        self._n = len(plants)
        self._bank = PlantBank(plants, scheduling)
        self._period = int(period_ns)
        self._delay = int(delay_ns)
        self._gap = int(gap_ns)
        self._max_burst = max(1, int(max_burst))
        self._max_backlog = int(max_backlog_ns)
        self._time: Optional[int] = None      # instant of the simulated state
        self._sample: Optional[Sample] = None  # actuator motion leaving that instant
        self._knots: Deque[Setpoint] = deque()  # [segment start (<= time), later points...]
        self._segment: Optional[Segment] = None
        self._resting = False
        self._published: Optional[int] = None  # latest published grid instant
        self.rests = 0     # times the actuator was taken to rest after a gap
        self.skipped = 0   # grid instants skipped (too far behind)
        self._resets_before = 0  # of the plant banks replaced by set_plant

    # ---- configuration ----------------------------------------------------------------------

    def set_plant(self, joint: int, plant: Optional[Plant],
                  scheduling: Optional[int] = None) -> None:
        """
        Simulate `joint` with `plant` from now on, undeflected (None: a rigid joint).

        `scheduling`: the joint whose position schedules its modes (None: its own).
        """
        plants = self._bank.plants
        plants[joint] = plant
        order = self._bank.scheduling
        order[joint] = joint if scheduling is None else scheduling
        bank = PlantBank(plants, order)
        for other in range(self._n):
            if other != joint and plants[other] is not None:
                bank.set_state(other, self._bank.state(other))
        self._resets_before += self._bank.resets
        self._bank = bank

    # ---- state ------------------------------------------------------------------------------

    @property
    def resets(self) -> int:
        """Return how many times a joint's plant restarted after a non-finite state."""
        return self._resets_before + self._bank.resets

    @property
    def started(self) -> bool:
        """Whether a first setpoint has arrived."""
        return self._time is not None

    @property
    def time_ns(self) -> Optional[int]:
        """Instant (ns) of the simulated state, None before the first setpoint."""
        return self._time

    @property
    def resting(self) -> bool:
        """Whether the actuator rests after a gap in the setpoints."""
        return self._resting

    def states(self) -> List[Optional[np.ndarray]]:
        """Return the state vector of each joint's plant (None for a rigid joint)."""
        return [self._bank.state(joint) for joint in range(self._n)]

    # ---- input ------------------------------------------------------------------------------

    def add(self, point: Setpoint) -> Optional[str]:
        """Queue one setpoint; return why it is dropped, or None when accepted."""
        t = point.time_ns
        if self._time is None:
            zero = np.zeros(self._n)
            self._time = t
            self._sample = Sample(point.positions,
                                  zero if point.velocities is None else point.velocities,
                                  zero if point.accelerations is None else point.accelerations)
            self._knots.append(point)
            self._published = -((-t) // self._period) * self._period - self._period
            return None
        latest = self._knots[-1].time_ns
        if t <= latest:
            return f'is not later than the latest setpoint (by {(latest - t) * 1e-9:.6f} s)'
        if t <= self._time:
            return f'is older than the simulated instant (by {(self._time - t) * 1e-9:.6f} s)'
        if self._resting:
            # The actuator rested at its position up to the simulated instant; move on from there.
            zero = np.zeros(self._n)
            self._knots.clear()
            self._knots.append(Setpoint(self._time, self._sample.p, zero, zero))
            self._resting = False
        self._knots.append(point)
        if self._segment is None:
            self._begin_segment()
        return None

    def _begin_segment(self) -> None:
        """Start the segment knots[0] -> knots[1] at the simulated instant (= knots[0])."""
        segment = Segment(self._knots[0], self._knots[1])
        self._impulse(segment.start.v - self._sample.v)
        self._segment = segment
        self._sample = segment.start

    def _impulse(self, jump: np.ndarray) -> None:
        """Apply an instantaneous actuator velocity change `jump` (x += B jump)."""
        if np.any(jump != 0.0):
            self._bank.impulse(jump)

    # ---- simulation -------------------------------------------------------------------------

    def _step(self, time_ns: int, sample: Sample) -> None:
        """Simulate every joint from the current instant and sample to `time_ns`, `sample`."""
        self._bank.step((time_ns - self._time) / _NS, self._sample, sample)
        self._time = time_ns
        self._sample = sample

    def advance_to(self, time_ns: int) -> None:
        """Simulate up to `time_ns`, which the known motion must cover."""
        while self._time < time_ns:
            if self._resting:
                self._step(time_ns, self._sample)
                return
            segment = self._segment
            if segment is None:
                raise ValueError(f'no setpoint after {self._time} ns to simulate up to '
                                 f'{time_ns} ns')
            if time_ns >= segment.t1:
                self._step(segment.t1, segment.end)
                self._knots.popleft()
                self._segment = None
                if len(self._knots) > 1:
                    self._begin_segment()
            else:
                self._step(time_ns, segment.sample(time_ns))

    def _rest(self) -> None:
        """Take the actuator to rest at the latest setpoint (it stops dead if it moved)."""
        self.advance_to(self._knots[-1].time_ns)
        zero = np.zeros(self._n)
        self._impulse(-self._sample.v)
        self._sample = Sample(self._sample.p, zero, zero)
        self._resting = True
        self.rests += 1

    def _output(self, time_ns: int) -> Output:
        deflections, rates = self._bank.deflections()
        sample = self._sample
        return Output(time_ns, sample.p.copy(), sample.v.copy(), deflections, rates,
                      self._bank.load_accelerations(sample.a, sample.p))

    def _grid_floor(self, time_ns: int) -> int:
        return (time_ns // self._period) * self._period

    def _publish_until(self, limit_ns: int, budget: int, outputs: List[Output]) -> int:
        """Append the states of the grid instants up to `limit_ns`; return the budget left."""
        last = self._grid_floor(limit_ns)
        first = self._published + self._period
        if last < first or budget <= 0:
            return budget
        if last - first > self._max_backlog:
            skip_to = max(first, last - (self._max_burst - 1) * self._period)
            self.skipped += (skip_to - first) // self._period
            first = skip_to
        last = min(last, first + (budget - 1) * self._period)
        for instant in range(first, last + 1, self._period):
            self.advance_to(instant)
            outputs.append(self._output(instant))
        self._published = last
        return budget - (last - first) // self._period - 1

    def tick(self, now_ns: int) -> List[Output]:
        """Return the states to publish at `now_ns` (clock time), oldest first."""
        if self._time is None:
            return []
        target = now_ns - self._delay
        outputs: List[Output] = []
        budget = self._max_burst
        if not self._resting:
            latest = self._knots[-1].time_ns
            budget = self._publish_until(min(target, latest), budget, outputs)
            caught_up = self._published >= self._grid_floor(latest)
            if target - latest > self._gap and caught_up:
                self._rest()
        if self._resting:
            self._publish_until(target, budget, outputs)
        return outputs


# ---------------------------------------------------------------------------------------------
# messages


class SetpointRejected(ValueError):
    """A trajectory message the simulator refuses; the message says why."""


def _values(values: Sequence[float], count: int, field: str, index: int,
            optional: bool) -> Optional[np.ndarray]:
    array = np.asarray(values, dtype=float)
    if optional and array.size == 0:
        return None
    if array.size != count:
        raise SetpointRejected(f'point {index}: {array.size} {field} for {count} joints')
    if not np.all(np.abs(array) <= MAX_ABS_VALUE):  # also refuses nan
        raise SetpointRejected(f'point {index}: {field} not finite or beyond '
                               f'{MAX_ABS_VALUE:g} ({array.tolist()})')
    return array


class TrajectoryParser:
    """Turns JointTrajectory messages into Setpoints in the simulator's joint order."""

    def __init__(self, names: Sequence[str]) -> None:
        self._names = tuple(names)
        self._index = {name: i for i, name in enumerate(self._names)}
        self._orders: Dict[Tuple[str, ...], Optional[np.ndarray]] = {}

    def _order(self, names: Tuple[str, ...]) -> Optional[np.ndarray]:
        """Return where each named joint goes (None: already in order); or raise."""
        if names in self._orders:
            return self._orders[names]
        unknown = [name for name in names if name not in self._index]
        if unknown:
            raise SetpointRejected(f'unknown joint(s): {", ".join(unknown)} (known: '
                                   f'{", ".join(self._names)})')
        duplicated = sorted({name for name in names if names.count(name) > 1})
        if duplicated:
            raise SetpointRejected(f'duplicated joint name(s): {", ".join(duplicated)}')
        missing = [name for name in self._names if name not in names]
        if missing:
            raise SetpointRejected(f'missing joint(s): {", ".join(missing)} (every message '
                                   'must give every joint)')
        order = None if names == self._names else np.array([self._index[n] for n in names])
        if len(self._orders) < 16:
            self._orders[names] = order
        return order

    def parse(self, message: JointTrajectory, now_ns: int) -> List[Setpoint]:
        """Return the message's points as Setpoints; or raise SetpointRejected."""
        order = self._order(tuple(message.joint_names))
        if not message.points:
            raise SetpointRejected('no points')
        count = len(self._names)

        def arranged(array: Optional[np.ndarray]) -> Optional[np.ndarray]:
            if array is None or order is None:
                return array
            result = np.empty(count)
            result[order] = array
            return result

        start = stamp_to_ns(message.header.stamp) or int(now_ns)
        points = []
        previous = None
        for k, point in enumerate(message.points):
            positions = _values(point.positions, count, 'positions', k, optional=False)
            velocities = _values(point.velocities, count, 'velocities', k, optional=True)
            accelerations = _values(point.accelerations, count, 'accelerations', k,
                                    optional=True)
            if accelerations is not None and velocities is None:
                raise SetpointRejected(f'point {k}: accelerations without velocities')
            time_ns = start + stamp_to_ns(point.time_from_start)
            if previous is not None and time_ns <= previous:
                raise SetpointRejected(f'point {k}: time_from_start does not increase')
            previous = time_ns
            points.append(Setpoint(time_ns, arranged(positions), arranged(velocities),
                                   arranged(accelerations)))
        return points


# ---------------------------------------------------------------------------------------------
# the node


class FlexibleAxisSim(Node):
    """Simulates the flexible joints driven by the joint_trajectory setpoints."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            names = declare_sim_parameters(self)
            self._config = sim_config_from_node(self)
        except ParameterError:
            self.destroy_node()
            raise
        self._names: Tuple[str, ...] = tuple(names)
        self._joint_count = len(names)
        self._parser = TrajectoryParser(names)
        ParameterGuard(self, sim_parameter_names(names), sim_config_from_values,
                       self._apply_config)
        config = self._config
        self._stream = PlantStream([config.plants[name] for name in names],
                                   period_ns=max(1, round(_NS / config.rate_hz)),
                                   delay_ns=round(config.delay_s * _NS),
                                   gap_ns=round(config.gap_timeout_s * _NS),
                                   scheduling=[self._scheduling(config, joint)
                                               for joint in range(len(names))])
        self.drops: Dict[str, int] = {}
        self.setpoints_accepted = 0
        self._rests = self._resets = self._skipped = 0

        self._deflection_pub = self.create_publisher(JointState, '~/deflection', QUEUE_DEPTH)
        self._joint_state_pub = self.create_publisher(JointState, 'joint_states', QUEUE_DEPTH)
        self._load_pub = self.create_publisher(JointState, '~/load_state', QUEUE_DEPTH)
        self._acceleration_pub = self.create_publisher(JointState, '~/load_acceleration',
                                                       QUEUE_DEPTH)
        deflection_seed, acceleration_seed = np.random.SeedSequence(config.noise_seed).spawn(2)
        self._deflection_noise = np.random.default_rng(deflection_seed)
        self._acceleration_noise = np.random.default_rng(acceleration_seed)
        self._subscription = self.create_subscription(JointTrajectory, 'joint_trajectory',
                                                      self._on_trajectory,
                                                      SETPOINT_QUEUE_DEPTH)
        self._messages = tuple(JointState(name=list(names)) for _ in range(4))
        self._timer = self.create_timer(1.0 / config.rate_hz, self._on_tick)
        self.get_logger().info(f'{len(names)} joint(s) {", ".join(names)}: {config.describe()}; '
                               'waiting for setpoints on '
                               f'{self._subscription.topic_name}')

    @property
    def config(self) -> SimConfig:
        """Return the configuration the plants run with."""
        return self._config

    @property
    def stream(self) -> PlantStream:
        """Return the ROS-free simulator (to read its state; the node alone feeds it)."""
        return self._stream

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # ---- parameters -------------------------------------------------------------------------

    def _scheduling(self, config: SimConfig, joint: int) -> int:
        """Index of the joint whose position schedules `joint`'s modes (its own if none)."""
        schedule = config.joints[joint].schedule
        if schedule is None or schedule.joint is None:
            return joint
        return self._names.index(schedule.joint)

    def _apply_config(self, config: SimConfig) -> None:
        changed = []
        for joint, name in enumerate(self._names):
            old, new = self._config, config
            if (old.joints[joint].modes != new.joints[joint].modes
                    or old.chains.get(name) != new.chains.get(name)
                    or _table(old.joints[joint].schedule) != _table(new.joints[joint].schedule)):
                self._stream.set_plant(joint, new.plants[name], self._scheduling(config, joint))
                changed.append(name)
        self._config = config
        if changed:
            self.get_logger().info(f'new plant for {", ".join(changed)} (restarted undeflected):'
                                   f' {config.describe()}')

    # ---- input ------------------------------------------------------------------------------

    def _drop(self, kind: str, reason: str) -> None:
        self.drops[kind] = self.drops.get(kind, 0) + 1
        total = sum(self.drops.values())
        self.get_logger().warning(f'setpoint dropped: {reason} ({total} dropped so far)',
                                  throttle_duration_sec=DROP_LOG_THROTTLE)

    def _on_trajectory(self, message: JointTrajectory) -> None:
        try:
            points = self._parser.parse(message, self._now_ns())
        except SetpointRejected as error:
            self._drop('message', str(error))
            return
        first = not self._stream.started
        for point in points:
            reason = self._stream.add(point)
            if reason is None:
                self.setpoints_accepted += 1
            else:
                self._drop('point', f'point at {point.time_ns * 1e-9:.6f} s {reason}')
        if first and self._stream.started:
            self.get_logger().info('first setpoint: the plant starts undeflected at '
                                   f'{self._stream.time_ns * 1e-9:.6f} s')

    # ---- output -----------------------------------------------------------------------------

    def _on_tick(self) -> None:
        stream = self._stream
        outputs = stream.tick(self._now_ns())
        if stream.rests != self._rests:
            self._rests = stream.rests
            self.get_logger().warning(
                f'no setpoint for {self._config.gap_timeout_s:g} s: the actuator rests at the '
                'latest setpoint position')
        if stream.resets != self._resets:
            self._resets = stream.resets
            self.get_logger().error('a plant state was not finite: restarted undeflected')
        if stream.skipped != self._skipped:
            self.get_logger().warning(f'output {stream.skipped - self._skipped} state(s) behind:'
                                      ' skipped', throttle_duration_sec=DROP_LOG_THROTTLE)
            self._skipped = stream.skipped
        for output in outputs:
            self._publish(output)

    def _publish(self, output: Output) -> None:
        # The four messages are reused (publish serialises them at once): filling fields is
        # several times cheaper than building messages, and this runs rate_hz times a second.
        deflection, actuator, load, acceleration = self._messages
        sec, nanosec = divmod(output.time_ns, _NS)
        for message in self._messages:
            message.header.stamp.sec = sec
            message.header.stamp.nanosec = nanosec
        deflections, accelerations = output.deflections, output.load_accelerations
        config, count = self._config, self._joint_count
        if config.measurement_noise > 0.0:
            noise = self._deflection_noise.standard_normal(count)
            deflections = deflections + config.measurement_noise * noise
        if config.acceleration_noise > 0.0:
            noise = self._acceleration_noise.standard_normal(count)
            accelerations = accelerations + config.acceleration_noise * noise
        deflection.position = deflections.tolist()
        deflection.velocity = output.deflection_rates.tolist()
        actuator.position = output.positions.tolist()
        actuator.velocity = output.velocities.tolist()
        load.position = (output.positions + output.deflections).tolist()
        load.velocity = (output.velocities + output.deflection_rates).tolist()
        acceleration.position = accelerations.tolist()
        self._deflection_pub.publish(deflection)
        self._joint_state_pub.publish(actuator)
        self._load_pub.publish(load)
        self._acceleration_pub.publish(acceleration)


def _table(schedule: Optional[FrequencySchedule]) -> Optional[tuple]:
    """Return the comparable contents of a frequency schedule (None stays None)."""
    if schedule is None:
        return None
    dampings = None if schedule.dampings is None else schedule.dampings.tolist()
    return (schedule.positions.tolist(), schedule.factors.tolist(), dampings, schedule.joint)


def main(args: Optional[Sequence[str]] = None) -> int:
    """Entry point of the flexible_axis_sim executable; returns the exit status."""
    return run_node(FlexibleAxisSim, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
