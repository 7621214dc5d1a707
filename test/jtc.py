"""
The joint_trajectory_controller's trajectory sampling and message validation, ported for tests.

An independent port (written for these tests, not shared with the package) of what a ros2_control
joint_trajectory_controller (ROS 2 Jazzy) does with a trajectory_msgs/JointTrajectory, from
ros2_controllers (jazzy branch):

- joint_trajectory_controller/src/trajectory.cpp: Trajectory::sample, interpolate_between_points
  (linear, cubic or quintic per segment, the coefficients in the source's own form: absolute
  positions, the time since the segment's start in seconds), set_point_before_trajectory_msg;
- joint_trajectory_controller/src/joint_trajectory_controller.cpp: validate_trajectory_msg and
  validate_trajectory_point_field (the rules for a message on ~/joint_trajectory, with the
  default parameters: no partial joint goals, zero velocity at the end, no integration, no
  effort interface), sort_to_local_joint_order.

Behaviour reproduced: the trajectory starts at header.stamp (at the first sample when the stamp
is zero); before the first point's instant the controller interpolates from its state when it
took the message (`before`: time and point; missing velocities/accelerations are zeros when the
first point has them) to the first point; between points i and i+1 it samples segment i on
[t_i, t_(i+1)); from the last point's instant on it holds the last point (velocities and
accelerations zero where the point gives none); before `before`'s time it gives nothing.
A segment uses the quintic when both its points have velocities and accelerations, the cubic
when both have velocities, the line otherwise. Times are integer nanoseconds, as rclcpp::Time.

`dtype=np.longdouble` evaluates the same polynomials in extended precision: the interpolant
of the message's doubles without the rounding of the controller's own double arithmetic.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Iterator, List, Optional, Sequence, Tuple

import numpy as np

FLOAT_EPSILON = float(np.finfo(np.float32).eps)  # std::numeric_limits<float>::epsilon()


@dataclass
class Point:
    """One trajectory point: time_from_start (ns) and its fields (empty lists when absent)."""

    time_ns: int
    positions: Sequence[float]
    velocities: Sequence[float] = field(default_factory=list)
    accelerations: Sequence[float] = field(default_factory=list)
    effort: Sequence[float] = field(default_factory=list)


def points_of(message) -> Tuple[int, List[str], List[Point]]:
    """(header.stamp in ns, joint_names, points) of a trajectory_msgs/JointTrajectory."""
    stamp = int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)
    points = [Point(int(p.time_from_start.sec) * 1_000_000_000 + int(p.time_from_start.nanosec),
                    list(p.positions), list(p.velocities), list(p.accelerations), list(p.effort))
              for p in message.points]
    return stamp, list(message.joint_names), points


def validate(joint_names: Sequence[str], points: Sequence[Point], controller_joints: Sequence[str],
             stamp_ns: int = 0, now_ns: int = 0, allow_partial_joints_goal: bool = False,
             allow_nonzero_velocity_at_trajectory_end: bool = False) -> Optional[str]:
    """
    Return why validate_trajectory_msg refuses the message, or None if it accepts it.

    Note what the controller does NOT check: duplicated joint names, non-finite values.
    """
    if not allow_partial_joints_goal and len(joint_names) != len(controller_joints):
        return "Joints on incoming trajectory don't match the controller joints."
    if not joint_names:
        return 'Empty joint names on incoming trajectory.'
    if not points:
        return 'Empty trajectory received.'
    for name in joint_names:
        if name not in controller_joints:
            return f"Incoming joint {name} doesn't match the controller's joints."
    if not allow_nonzero_velocity_at_trajectory_end:
        for name, velocity in zip(joint_names, points[-1].velocities):
            if abs(velocity) > FLOAT_EPSILON:
                return f'Velocity of last trajectory point of joint {name} is not zero'
    if stamp_ns != 0 and stamp_ns + points[-1].time_ns < now_ns:
        return 'Received trajectory with non-zero start time that ends in the past'
    previous = 0
    for i, point in enumerate(points):
        if i > 0 and point.time_ns <= previous:
            return (f'Time between points {i - 1} and {i} is not strictly increasing')
        previous = point.time_ns
        count = len(joint_names)
        for name, values, allow_empty in (('positions', point.positions, False),
                                          ('velocities', point.velocities, True),
                                          ('accelerations', point.accelerations, True)):
            if not (allow_empty and len(values) == 0) and len(values) != count:
                return (f'Mismatch between joint_names size ({count}) and {name} '
                        f'({len(values)}) at point #{i}.')
        if len(point.effort):
            return ('Trajectories with effort fields are only supported for controllers '
                    "using the 'effort' command interface.")
    return None


def sort_to_local_joint_order(joint_names: Sequence[str], points: Sequence[Point],
                              controller_joints: Sequence[str]) -> List[Point]:
    """Reorder every field of every point into the controller's joint order."""
    where = [list(joint_names).index(name) for name in controller_joints]

    def remap(values):
        return [values[k] for k in where] if len(values) else []
    return [Point(p.time_ns, remap(p.positions), remap(p.velocities), remap(p.accelerations))
            for p in points]


def coefficients(a: Point, b: Point, duration_s: float, dtype=float) -> Tuple[int, np.ndarray]:
    """
    Return (degree, c) of interpolate_between_points from `a` to `b`: c (6, joints).

    c in the source's form: position = sum_k c[k] t^k, t the time since `a` (s).
    """
    has_velocity = len(a.velocities) > 0 and len(b.velocities) > 0
    has_accel = len(a.accelerations) > 0 and len(b.accelerations) > 0
    p0, p1 = np.asarray(a.positions, dtype), np.asarray(b.positions, dtype)
    c = np.zeros((6,) + p0.shape, dtype)
    c[0] = p0
    T = np.asarray(duration_s, dtype)
    nonzero = np.all(np.asarray(duration_s) != 0.0)  # (the source skips T == 0)
    if not has_velocity and not has_accel:
        if nonzero:
            c[1] = (p1 - p0) / T
        return 1, c
    v0, v1 = np.asarray(a.velocities, dtype), np.asarray(b.velocities, dtype)
    c[1] = v0
    if has_velocity and not has_accel:
        if nonzero:
            c[2] = (-3.0 * p0 + 3.0 * p1 - 2.0 * v0 * T - v1 * T) / T ** 2
            c[3] = (2.0 * p0 - 2.0 * p1 + v0 * T + v1 * T) / T ** 3
        return 3, c
    a0, a1 = np.asarray(a.accelerations, dtype), np.asarray(b.accelerations, dtype)
    c[2] = 0.5 * a0
    if nonzero:
        T2, T3, T4, T5 = T ** 2, T ** 3, T ** 4, T ** 5
        c[3] = (-20.0 * p0 + 20.0 * p1 - 3.0 * a0 * T2 + a1 * T2 - 12.0 * v0 * T
                - 8.0 * v1 * T) / (2.0 * T3)
        c[4] = (30.0 * p0 - 30.0 * p1 + 3.0 * a0 * T2 - 2.0 * a1 * T2 + 16.0 * v0 * T
                + 14.0 * v1 * T) / (2.0 * T4)
        c[5] = (-12.0 * p0 + 12.0 * p1 - a0 * T2 + a1 * T2 - 6.0 * v0 * T
                - 6.0 * v1 * T) / (2.0 * T5)
    return 5, c


def derivatives(c: np.ndarray, t) -> np.ndarray:
    """Position, velocity, acceleration, jerk of the polynomial c (6, ...) at t: (4, ...)."""
    t = np.asarray(t, dtype=c.dtype)
    result = []
    for order in range(4):
        value = np.zeros(np.broadcast_shapes(c.shape[1:], t.shape), c.dtype)
        for k in range(5, order - 1, -1):  # Horner
            factor = np.prod(np.arange(k - order + 1, k + 1, dtype=float))
            value = value * t + factor * c[k]
        result.append(value)
    return np.array(result)


class Trajectory:
    """One received message as the controller samples it (Trajectory of trajectory.cpp)."""

    def __init__(self, stamp_ns: int, points: Sequence[Point], before_ns: int,
                 before: Point, dtype=float) -> None:
        self.points = list(points)
        self.start_ns = stamp_ns if stamp_ns != 0 else before_ns
        self.before_ns = before_ns
        first = self.points[0]
        # set_point_before_trajectory_msg: zeros for the fields the first point has
        before = Point(before_ns, list(before.positions),
                       list(before.velocities) or ([0.0] * len(first.velocities)
                                                   if len(first.velocities) else []),
                       list(before.accelerations) or ([0.0] * len(first.accelerations)
                                                      if len(first.accelerations) else []))
        self.before = before
        self.dtype = dtype

    def times_ns(self) -> np.ndarray:
        """Absolute instant (ns) of every point."""
        return np.array([self.start_ns + p.time_ns for p in self.points], dtype=np.int64)

    def segments(self) -> Iterator[Tuple[int, int, int, np.ndarray]]:
        """Yield (t0_ns, t1_ns, degree, c) of every segment between two points."""
        times = self.times_ns()
        for i in range(len(self.points) - 1):
            duration = int(times[i + 1] - times[i]) * 1e-9
            degree, c = coefficients(self.points[i], self.points[i + 1], duration, self.dtype)
            yield int(times[i]), int(times[i + 1]), degree, c

    def polynomials(self) -> Tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        """
        Return every segment at once: starts (ns), widths (s), degree, c (6, segments, joints).

        For points that all give the same fields (one degree for every segment).
        """
        times = self.times_ns()
        fields = []
        for name in ('positions', 'velocities', 'accelerations'):
            rows = [list(getattr(p, name)) for p in self.points]
            fields.append(np.array(rows) if all(rows) else [])
        widths = np.diff(times) * 1e-9

        def end(index):
            return Point(0, *(f[index] if len(f) else [] for f in fields))
        degree, c = coefficients(end(slice(None, -1)), end(slice(1, None)), widths[:, None],
                                 self.dtype)
        return times[:-1], widths, degree, c

    def sample(self, time_ns: int) -> Optional[np.ndarray]:
        """Return the commanded (position, velocity, acceleration) (3, joints) at `time_ns`."""
        if time_ns < self.before_ns:
            return None
        times = self.times_ns()
        if time_ns < times[0]:
            return self._between(self.before_ns, self.before, int(times[0]), self.points[0],
                                 time_ns)
        for i in range(len(self.points) - 1):
            if times[i] <= time_ns < times[i + 1]:
                return self._between(int(times[i]), self.points[i], int(times[i + 1]),
                                     self.points[i + 1], time_ns)
        last = self.points[-1]
        count = len(last.positions)
        return np.array([last.positions, list(last.velocities) or [0.0] * count,
                         list(last.accelerations) or [0.0] * count], dtype=self.dtype)

    def _between(self, time_a: int, a: Point, time_b: int, b: Point, time_ns: int) -> np.ndarray:
        """interpolate_between_points: clamped to the segment, linear outside it."""
        so_far = time_ns - time_a
        between = time_b - time_a
        if so_far < 0 or so_far > between:  # clamped, velocities and accelerations dropped
            so_far = min(max(so_far, 0), between)
            a = Point(a.time_ns, a.positions)
            b = Point(b.time_ns, b.positions)
        _, c = coefficients(a, b, between * 1e-9, self.dtype)
        return derivatives(c, so_far * 1e-9)[:3]


def _real_roots(coefficients: np.ndarray) -> np.ndarray:
    """Real roots (nan where none) of polynomials, highest power first: (degree, n) -> (d-1, n)."""
    coefficients = coefficients.astype(float)
    degree = coefficients.shape[0] - 1
    roots = np.full((degree, coefficients.shape[1]), np.nan)
    lead = np.argmax(coefficients != 0.0, axis=0)  # the first nonzero coefficient
    for first in range(degree):
        chosen = (lead == first) & np.any(coefficients != 0.0, axis=0)
        order = degree - first
        if not chosen.any() or order == 0:
            continue
        part = coefficients[first:, chosen]
        companion = np.zeros((part.shape[1], order, order))
        companion[:, 0, :] = -(part[1:] / part[0]).T
        for i in range(1, order):
            companion[:, i, i - 1] = 1.0
        eigen = np.linalg.eigvals(companion)
        real = np.abs(eigen.imag) <= 1e-9 * np.maximum(1.0, np.abs(eigen.real))
        roots[:order, chosen] = np.where(real, eigen.real, np.nan).T
    return roots


def segment_peaks(c: np.ndarray, duration_s) -> np.ndarray:
    """
    Return the peaks over [0, duration] of |velocity|, |acceleration|, |jerk|: (3, ...).

    `c` (6, ...) are polynomials in the source's form, `duration_s` broadcasts with c[0].
    Exact: a derivative's extremes are at the ends or at real roots of the next derivative
    (companion-matrix eigenvalues), evaluated in `c`'s precision.
    """
    c = np.asarray(c)
    flat = c.reshape(6, -1)
    width = np.broadcast_to(np.asarray(duration_s, dtype=float), c.shape[1:]).reshape(-1)
    ends = np.stack([np.zeros_like(width), width])
    peaks = np.zeros((3, flat.shape[1]))
    for k in (1, 2, 3):
        # the (k+1)-th derivative, highest power first: its roots are the k-th's extremes
        slope = np.stack([math.perm(i, k + 1) * flat[i] for i in range(5, k, -1)])
        times = np.concatenate([ends, _real_roots(slope)]) if len(slope) > 1 else ends
        inside = np.isfinite(times) & (times >= 0.0) & (times <= width)
        times = np.where(inside, times, 0.0)
        values = derivatives(flat, times.astype(flat.dtype))[k]
        peaks[k - 1] = np.max(np.where(inside, np.abs(values.astype(float)), 0.0), axis=0)
    return peaks.reshape((3,) + c.shape[1:])


ROUNDING_ULPS = (180.0, 550.0, 2700.0)
"""
K_k of ROUNDING_FLOOR: how many ulp of the joint's position scale reach the k-th derivative.

A segment of length h interpolates doubles with a few ulp(|p|) of error each (16 assumed: the
core's evaluation), through the Hermite basis (peaks 1.875, 5.77, 60 / h^k of the position's
basis: x 2 ends x 16 = 60, 185, 1920), and the controller rounds 20 p0, 30 p0, 12 p0 (and the
p1 terms) before they cancel: velocity (3 x 10 + 4 x 15 + 5 x 6) = 120, acceleration
(6 x 10 + 12 x 15 + 20 x 6) = 360, jerk (6 x 10 + 24 x 15 + 60 x 6) = 780 ulp / h^k.
"""


def rounding_floor(duration_s: float, position_scale: float) -> np.ndarray:
    """Bound (3,) on what rounding moves |v|, |a|, |j| on a segment: K_k ulp / h^k."""
    ulp = float(np.spacing(abs(position_scale)))
    return np.array([k * ulp / duration_s ** (i + 1) for i, k in enumerate(ROUNDING_ULPS)])
