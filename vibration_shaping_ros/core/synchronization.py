"""
How the joints of one goal move together: ruckig's vocabulary, 'none', 'time' or 'phase'.

- 'none': each joint as fast as its own limits allow, with its own filter chain.
- 'time': the joints planned from rest arrive together (shaped_motion.synchronized: the faster
  ones are slowed by time-scaling their reference).
- 'phase': the joints move on the straight line between start and goal in joint space. One
  motion is planned for a lead joint (the one moving farthest) and every other joint is its
  affine image, q_i(t) = o_i + r_i q_lead(t) with r_i = (goal_i - start_i) / (goal_lead -
  start_lead): the reference, the filter chain and so the output are images of the lead's, so
  the path is the straight line up to rounding, shaping included. The lead is planned within
  min_i limit_i / |r_i| (each image then holds its own joint's velocity, acceleration and jerk
  limits), and its filter chain holds every mode of every joint of the goal (phase_modes): each
  joint cancels the others' modes too, which matters for an arm whose bending mode several
  joints excite.

A moving phase motion can be replanned as one (phase_replanned) when the new goal lies on the
line it moves on: its state (velocity, acceleration) is then collinear with the way to the
goal, as ruckig requires to plan a phase-synchronised motion from a moving state. Otherwise the
caller falls back to 'time' (replans per joint).

path_deviation measures how far a multi-joint motion leaves the straight line: what 'none' and
'time' cost, and what 'phase' keeps at rounding level.
"""
from __future__ import annotations

from dataclasses import replace
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .controller_points import ControllerPoints
from .hermite import interpolate_segments
from .limits import JointLimits, Mode
from .methods import MotionPlanner
from .reference import PiecewiseReference
from .shaped_motion import ShapedMotion, synchronized
from .trajectory_shaping import chain_modes

SYNCHRONIZATIONS = ('none', 'time', 'phase')
"""Values of the generator's `synchronization` parameter."""

MAX_PHASE_IMPULSES = 32
"""Most impulses a phase motion's shaper may have. The shaper of a phase motion is the
convolution of one shaper per mode of the goal's joints, so its impulses multiply (ZVD on five
modes: 3^5 = 243), and the cost of sampling a motion grows with the square of its impulses
(243 take seconds to prepare). Phase needs a shaper of few impulses (zv: 2^5 = 32)."""

COLLINEAR_TOLERANCE = 1e-9
"""A goal is on a phase motion's line within this, relative to the joints' distance to go."""

_PROPORTIONAL = 1e-11  # images of one motion have coefficients proportional to this, relative


def phase_modes(planners: Sequence[MotionPlanner]) -> Tuple[Mode, ...]:
    """Return every mode of `planners`' joints once, lowest frequency first."""
    return chain_modes([planner.modes for planner in planners])


def _lead_planner(planners: Sequence[MotionPlanner], limits: JointLimits) -> MotionPlanner:
    """Return the lead's planner: the common method, every mode, `limits`; check its size."""
    methods = {(planner.profile, planner.shaper) for planner in planners}
    if len(methods) != 1:
        raise ValueError(f'phase synchronisation needs one method for all joints, got '
                         f'{sorted(methods)}')
    base = planners[0]
    lead = MotionPlanner(base.profile, limits, phase_modes(planners), base.shaper, base.vtol,
                         base.periods)
    if lead.shaper_impulses > MAX_PHASE_IMPULSES:
        raise ValueError(f'shaper {base.shaper} for the {len(lead.modes)} modes of these '
                         f'joints has {lead.shaper_impulses} impulses, more than phase '
                         f'synchronisation allows ({MAX_PHASE_IMPULSES}): choose a shaper of '
                         f'fewer impulses (zv), or synchronization time')
    return lead


def check_phase(planners: Sequence[MotionPlanner]) -> None:
    """Raise ValueError if `planners`' joints cannot all move in one phase motion."""
    _lead_planner(planners, planners[0].limits)


def _lead_limits(limits: Sequence[JointLimits], ratios: Sequence[float], lead: int
                 ) -> JointLimits:
    """Return the lead's limits within which each image r_i q_lead holds joint i's limits."""
    chosen = [(limit, abs(ratio)) for limit, ratio in zip(limits, ratios) if ratio != 0.0]
    return JointLimits(min(limit.max_velocity / ratio for limit, ratio in chosen),
                       min(limit.max_acceleration / ratio for limit, ratio in chosen),
                       min(limit.max_jerk / ratio for limit, ratio in chosen),
                       limits[lead].min_position, limits[lead].max_position)


def _image(lead: ShapedMotion, anchor: Tuple[float, float], ratio: float, limits: JointLimits,
           goal: float) -> ShapedMotion:
    """
    Return the image q = anchor[1] + ratio (q_lead - anchor[0]) of `lead`.

    It ends exactly at `goal` and is checked against `limits`.

    The reference planner is the lead's scaled by |ratio| (a later replan of this joint on
    its own keeps the pace of the phase motion).
    """
    reference = lead.reference
    image = PiecewiseReference(reference.breaks, ratio * reference.coefficients,
                               anchor[1] + ratio * (reference.origin - anchor[0]), goal)
    planner = lead.planner
    scale = abs(ratio)
    planner = replace(planner, max_velocity=planner.max_velocity * scale,
                      max_acceleration=planner.max_acceleration * scale,
                      max_jerk=planner.max_jerk * scale)
    if math.isinf(lead.limits.max_jerk):
        limits = replace(limits, max_jerk=math.inf)
    motion = replace(lead, reference=image, planner=planner, limits=limits)
    # its sampler maps the lead's Taylor data (the same intervals) instead of evaluating
    motion.__dict__['sampler'] = lead.sampler.image(motion, lead, ratio,
                                                    anchor[1] - ratio * anchor[0])
    return motion


def phase_planned(planners: Sequence[MotionPlanner], starts: Sequence[float],
                  goals: Sequence[float], start_time: float) -> List[ShapedMotion]:
    """
    Plan the joints from rest at `starts` to `goals` on one straight line (see the module).

    All `planners` must share one profile and shaper. A joint that does not move rests (its
    own planner's motion to where it is, as without synchronisation). Raises
    ValueError for a goal outside a joint's bounds, RuntimeError if no motion fits.
    """
    starts = [float(x) for x in starts]
    goals = [float(x) for x in goals]
    for planner, start, goal in zip(planners, starts, goals):
        planner.limits.check_position(start)
        planner.limits.check_position(goal)
    deltas = [goal - start for start, goal in zip(starts, goals)]
    lead = int(np.argmax(np.abs(deltas)))
    if deltas[lead] == 0.0:
        return [planner.plan(start, start, start_time)
                for planner, start in zip(planners, starts)]
    ratios = [delta / deltas[lead] for delta in deltas]
    moving = [planner for planner, ratio in zip(planners, ratios) if ratio != 0.0]
    planner = _lead_planner(moving, _lead_limits([p.limits for p in planners], ratios, lead))
    motion = planner.plan(starts[lead], goals[lead], start_time)
    return [_image(motion, (starts[lead], start), ratio, own.limits, goal)
            if ratio != 0.0 else own.plan(start, start, start_time)
            for own, start, goal, ratio in zip(planners, starts, goals, ratios)]


def planned_together(planners: Sequence[MotionPlanner], starts: Sequence[float],
                     goals: Sequence[float], start_time: float, synchronization: str
                     ) -> List[ShapedMotion]:
    """
    Plan the joints from rest at `starts` to `goals`, synchronised as `synchronization` says.

    'none': each with its own planner; 'time': those stretched to end together
    (shaped_motion.synchronized); 'phase': phase_planned. Raises ValueError for another value.
    """
    if synchronization not in SYNCHRONIZATIONS:
        raise ValueError(f'unknown synchronization {synchronization!r}')
    if synchronization == 'phase':
        return phase_planned(planners, starts, goals, start_time)
    motions = [planner.plan(start, goal, start_time)
               for planner, start, goal in zip(planners, starts, goals)]
    return synchronized(motions) if synchronization == 'time' else motions


def _ratio(motion: ShapedMotion, lead: ShapedMotion) -> Optional[float]:
    """Return r with motion = o + r lead (same breaks and chain), else None."""
    a, b = motion.reference, lead.reference
    if not (np.array_equal(a.breaks, b.breaks) and motion.smoothing == lead.smoothing
            and motion.shaper == lead.shaper and motion.valid_from == lead.valid_from):
        return None
    x, y = a.coefficients[:, 1:].ravel(), b.coefficients[:, 1:].ravel()
    ratio = float(x @ y / (y @ y))
    if np.max(np.abs(x - ratio * y)) > _PROPORTIONAL * np.max(np.abs(x)):
        return None
    return ratio


def phase_replanned(motions: Sequence[ShapedMotion], time: float, goals: Sequence[float]
                    ) -> Tuple[Optional[List[ShapedMotion]], str]:
    """
    Replan a moving phase motion to `goals` from `time` (s) as one, if the goals allow.

    `motions` are the joints' current motions. Return (the new motions, '') when they are
    images of one motion (phase_planned or an earlier phase replan) and the goals lie on its
    line, else (None, why not): the caller replans them otherwise. The new motions keep the
    line, their own limits and each joint's filter chain (the common one).
    """
    goals = [float(goal) for goal in goals]
    moving = [k for k, motion in enumerate(motions) if time < motion.end_time]
    if not moving:
        return None, 'no joint is moving'
    lead = max(moving, key=lambda k: float(np.max(np.abs(motions[k].reference.coefficients))))
    ratios = []
    for k, motion in enumerate(motions):
        ratio = _ratio(motion, motions[lead]) if k in moving else 0.0
        if ratio is None:
            return None, 'the joints do not move as one phase motion'
        ratios.append(ratio)
    positions = [motion.reference.state(time)[0] for motion in motions]
    misses = [abs(goal - (p + ratio * (goals[lead] - positions[lead])))
              for goal, p, ratio in zip(goals, positions, ratios)]
    scale = max(max(abs(goal - p) for goal, p in zip(goals, positions)), 1e-12)
    if max(misses) > COLLINEAR_TOLERANCE * scale:
        return None, (f'the goal is {max(misses):.3g} off the line the joints move on (its '
                      f'state is not collinear with the way to the goal)')
    limits = _lead_limits([m.limits for m in motions], ratios, lead)
    try:
        lead_motion = replace(motions[lead], limits=limits).replanned(time, goals[lead])
    except (ValueError, RuntimeError) as error:
        return None, f'the lead joint cannot be replanned: {error}'
    replanned = [_image(lead_motion, (positions[lead], p), ratio, motion.limits, goal)
                 if ratio != 0.0 else motion
                 for motion, p, ratio, goal in zip(motions, positions, ratios, goals)]
    for motion in replanned:
        if motion.limit_violations(lead_motion.valid_from):
            return None, 'an image of the replanned lead breaks a limit'
    return replanned, ''


def distance_from_line(positions: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """
    Return the largest distance (joint units, Euclidean) of `positions` from a segment.

    `positions` (n, joints) are points of a joint-space path; the segment goes from `start`
    to `goal` (joints,).
    """
    positions = np.asarray(positions, dtype=float)
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    direction = goal - start
    length = float(direction @ direction)
    if length == 0.0:
        return float(np.max(np.linalg.norm(positions - start, axis=1), initial=0.0))
    offsets = positions - start
    away = offsets - np.clip(offsets @ direction / length, 0.0, 1.0)[:, None] * direction
    return math.sqrt(np.max(np.einsum('ij,ij->i', away, away), initial=0.0))


def points_path_deviation(points: ControllerPoints, per_segment: int = 16) -> float:
    """
    Return the largest distance of the controller's interpolation of `points` from its chord.

    The chord is the segment from the first point's positions to the last one's; the
    interpolation (hermite.interpolate_segments) is taken at the points and `per_segment`
    instants per segment between them.
    """
    fractions = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
    positions = points.positions
    within = interpolate_segments(points.times, positions, points.velocities,
                                  points.accelerations, fractions)
    # (the last point is the chord's end: at distance 0)
    return distance_from_line(within.reshape(-1, positions.shape[1]), positions[0],
                              positions[-1])


def path_deviation(motions: Sequence[ShapedMotion], starts: Sequence[float],
                   goals: Sequence[float], samples: int = 2001) -> float:
    """
    Return the largest distance (joint units, Euclidean) of a motion from its straight path.

    The path is the segment from `starts` to `goals` in joint space; the distance of the
    joints' positions q(t) to it is taken at `samples` instants over the whole motion (the
    motions' events included) and maximised.
    """
    first = min(motion.start_time for motion in motions)
    last = max(motion.end_time for motion in motions)
    times = np.union1d(np.linspace(first, last, samples),
                       np.concatenate([m.event_times() for m in motions]))
    times = times[(times >= first) & (times <= last)]
    q = np.array([motion.evaluate(times, 1)[0] for motion in motions]).T  # (n, joints)
    return distance_from_line(q, starts, goals)
