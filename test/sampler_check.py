"""Shared check: ShapedMotion.state_at (the fast sampler) agrees with ShapedMotion.evaluate."""
import math

import numpy as np

_EPS = float(np.finfo(float).eps)


def assert_sampler_agrees(motion, times, relative=1e-12, peaks=None):
    """
    Check that state_at equals evaluate at `times`, derivative by derivative.

    Allowed: `relative` x the derivative's peak over `peaks` (states (4, n) of the same motion,
    e.g. a denser sample with the event times; default: over `times`), 1e-12 x its limit (a
    motion at rest has nothing to scale by), and the rounding that both evaluators amplify
    with a smoothing decay s: E^(k) = q^(k-1) - s E^(k-1) and the kernel height c give the
    k-th derivative ~ eps |q - q_0| c s^(k-1) (64 times that is allowed). Times at an event
    (within rounding) are left out: a derivative may jump there, the sampler is
    right-continuous and evaluate takes whichever side its rounding lands on.
    """
    times = np.asarray(times, dtype=float)
    events = motion.event_times()
    gap = np.min(np.abs(times[:, None] - events[None, :]), axis=1)
    times = times[gap > np.maximum(1e-9, 8 * np.spacing(np.abs(times)))]
    exact = motion.evaluate(times)
    fast = np.array([motion.state_at(t) for t in times]).reshape(-1, 4).T
    states = exact if peaks is None else peaks
    scale = np.max(np.abs(states), axis=1, initial=0.0)
    scale[0] = max(scale[0], abs(motion.start_position), abs(motion.goal), 1.0)
    limits = motion.limits
    allowed = relative * scale + 1e-12 * np.array([
        0.0, limits.max_velocity, limits.max_acceleration,
        limits.max_jerk if math.isfinite(limits.max_jerk) else 0.0])
    if motion.smoothing is not None and motion.smoothing.decay > 0.0:
        span = float(np.max(np.abs(states[0] - motion.start_position), initial=0.0))
        height, decay = motion.smoothing.height, motion.smoothing.decay
        allowed[1:] += 64 * _EPS * span * height * decay ** np.arange(3)
    errors = np.abs(fast - exact)
    assert np.all(errors <= allowed[:, None]), np.max(errors, axis=1) / allowed
