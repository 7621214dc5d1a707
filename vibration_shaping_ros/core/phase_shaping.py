"""
Phase-wise shaping: each acceleration change of a reference filtered by a shaper of its own.

A ruckig reference (jerk-limited, or acceleration-limited with an infinite jerk) has a
piecewise-linear acceleration that is constant between its changes. Written as a sum of
edges, each edge e is a change Delta a_e of the acceleration over [s_e, s_e + W_e] (a ramp of
constant jerk, or a step when W_e = 0):

    a(t) = sum_e Delta a_e R_e(t - s_e),     R_e(u) = clip(u / W_e, 0, 1)

Each edge gets its own filter (EdgeFilter): optionally a box of length L (a step becomes a
ramp of width L: the jerk-limited profile's smoothing, whose zeros cancel the mode of period
L / m), then a shaper (impulses A_k >= 0 at t_k, sum 1), then a pure delay d_e. The output

    a_out(t) = sum_e sum_k A_ek Delta a_e R'_e(t - s_e - t_ek - d_e)

is again piecewise linear; integrated from rest it is a PiecewiseReference (exact, the
motion's own breaks), so ShapedMotion evaluates it and checks its limits as any motion's.

Alignment (ends at rest, at the goal). The final acceleration is sum Delta a_e = 0 whatever the
filters. The final velocity is -sum Delta a_e o_e, o_e the mean time of edge e's output; the
edges are grouped into phases (between two instants where the reference's acceleration is
zero: the acceleration and the deceleration of a move with a cruise, the whole move without
one), each phase's Delta a summing to zero, and the delays give every edge the same mean
filter delay (the largest of the first phase; later phases may be advanced): the final velocity
is then exactly the reference's, zero, and the output cruises as long as the reference. The
final position moves with the filters' second moments only; the planner
(scheduled_planning.py) plans the reference to a corrected goal until the output ends at the
goal to rounding (the last position is then the goal exactly).

Limits: within one edge the output is a convex combination of shifted copies of the edge, so
its jerk stays within the reference's and each phase's acceleration within [-A, A]; the
velocity of a phase with aligned delays reaches the reference's. Edges of neighbouring phases
may overlap on short moves and add their jerks: the planner checks every motion
(ShapedMotion.limit_violations) and lowers the reference's limits until the output fits.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

from .reference import DEGREE, PiecewiseReference
from .shapers import identity, Shaper

_ZERO = 1e-12      # relative: an acceleration (or its change) below this x the peak is zero


@dataclass(frozen=True)
class Edge:
    """A change `change` (unit/s^2) of the acceleration over [start, start + width] (s)."""

    start: float
    width: float
    change: float


@dataclass(frozen=True)
class EdgeFilter:
    """Box of `box` s (0: none; steps only), then `shaper`, then a pure `delay` (s)."""

    shaper: Shaper = identity()
    box: float = 0.0
    delay: float = 0.0

    def width(self, edge: Edge) -> float:
        """Width (s) of the edge's output ramp (the box's for a step)."""
        return edge.width if edge.width > 0.0 else self.box

    def mean_delay(self, edge: Edge) -> float:
        """Mean time (s) of the edge's output after the reference's, without the delay."""
        amplitudes, times = self.shaper.amplitudes, self.shaper.times
        return 0.5 * (self.width(edge) - edge.width) + float(amplitudes @ times)

    def span(self, edge: Edge) -> Tuple[float, float]:
        """First and last instants (s) of the edge's output."""
        first = edge.start + self.delay + float(self.shaper.times[0])
        return first, edge.start + self.delay + float(self.shaper.times[-1]) + self.width(edge)


def reference_edges(reference: PiecewiseReference) -> List[Edge]:
    """
    Return the edges of a reference whose acceleration is piecewise linear, in time order.

    Raises ValueError for a reference of higher degree (cubic, quintic families).
    """
    rows = reference.coefficients
    if np.any(rows[:, 4:] != 0.0):
        raise ValueError('phase-wise shaping needs a ruckig reference (piecewise-linear '
                         'acceleration)')
    widths = np.diff(reference.breaks)
    first = 2.0 * rows[:, 2]
    last = first + 6.0 * rows[:, 3] * widths
    peak = max(float(np.max(np.abs(first))), float(np.max(np.abs(last))), 1e-300)
    edges, level = [], 0.0
    for start, width, low, high in zip(reference.breaks[:-1], widths, first, last):
        if abs(low - level) > _ZERO * peak:
            edges.append(Edge(float(start), 0.0, float(low - level)))
        if abs(high - low) > _ZERO * peak:
            edges.append(Edge(float(start), float(width), float(high - low)))
        level = high
    if abs(level) > _ZERO * peak:
        edges.append(Edge(float(reference.breaks[-1]), 0.0, float(-level)))
    return edges


def phases(edges: Sequence[Edge]) -> List[int]:
    """Phase index of each edge: a phase ends where the acceleration is back to zero."""
    peak = max((abs(edge.change) for edge in edges), default=1.0)
    index, level, out = 0, 0.0, []
    for edge in edges:
        out.append(index)
        level += edge.change
        if abs(level) <= 1e-9 * peak:
            index += 1
            level = 0.0
    return out


def aligned(edges: Sequence[Edge], filters: Sequence[EdgeFilter]) -> List[EdgeFilter]:
    """
    Return `filters` with delays giving every edge one mean delay: the first phase's largest.

    Later phases may so be advanced (a negative delay: the deceleration starts earlier when
    its filters are shorter), so the output cruises as long as the reference.
    """
    groups = phases(edges)
    means = [f.mean_delay(e) for e, f in zip(edges, filters)]
    common = max(mean for mean, group in zip(means, groups) if group == groups[0])
    return [EdgeFilter(f.shaper, f.box, common - mean) for f, mean in zip(filters, means)]


def shaped_reference(reference: PiecewiseReference, edges: Sequence[Edge],
                     filters: Sequence[EdgeFilter]) -> PiecewiseReference:
    """
    Return the output of the filtered edges integrated from the reference's start at rest.

    Its final position is what the filters make of the reference (not pinned to its goal).
    """
    starts, widths, changes = [], [], []
    for edge, edge_filter in zip(edges, filters):
        width = edge_filter.width(edge)
        for amplitude, time in zip(edge_filter.shaper.amplitudes, edge_filter.shaper.times):
            starts.append(edge.start + edge_filter.delay + time)
            widths.append(width)
            changes.append(amplitude * edge.change)
    starts, widths, changes = np.array(starts), np.array(widths), np.array(changes)
    ends = starts + widths
    begin = reference.start_time
    breaks = np.unique(np.concatenate([[begin], starts, ends]))
    # merge instants closer than rounding (equal delays computed along different paths)
    keep = np.concatenate([[True], np.diff(breaks) > 1e-12 * max(1.0, abs(breaks[-1]))])
    breaks = breaks[keep]
    left = breaks[:-1]
    ramp = widths > 0.0
    # acceleration at each interval's start and jerk inside it (ramps active there)
    progress = np.where(ramp[None, :], np.clip((left[:, None] - starts[None, :])
                                               / np.where(ramp, widths, 1.0)[None, :], 0.0,
                                               1.0),
                        (left[:, None] >= starts[None, :] - 1e-12).astype(float))
    acceleration = progress @ changes
    inside = ramp[None, :] & (left[:, None] >= starts[None, :] - 1e-12) & (
        left[:, None] < ends[None, :] - 1e-12)
    jerk = inside.astype(float) @ np.where(ramp, changes / np.where(ramp, widths, 1.0), 0.0)
    h = np.diff(breaks)
    rows = np.zeros((len(h), DEGREE + 1))
    position = velocity = 0.0
    for i, (step, a, j) in enumerate(zip(h, acceleration, jerk)):
        rows[i, :4] = position, velocity, a / 2.0, j / 6.0
        position += velocity * step + a * step * step / 2.0 + j * step ** 3 / 6.0
        velocity += a * step + j * step * step / 2.0
    return PiecewiseReference(breaks, rows, reference.first_position)
