"""Shared check: ShapedMotion.state_at (the fast sampler) agrees with ShapedMotion.evaluate."""
import numpy as np


def assert_sampler_agrees(motion, times, relative=1e-12, peaks=None):
    """
    Check that state_at equals evaluate at `times` within `relative` of each derivative's peak.

    Times at an event (within rounding) are left out. The peaks are taken over `peaks`
    (states (4, n) of the same motion, e.g. a denser sample with the event times) if given,
    else over `times`; the position's scale is at least the largest |position| of the motion
    and 1.
    """
    times = np.asarray(times, dtype=float)
    # At an event a derivative may jump: the sampler is right-continuous there, evaluate takes
    # whichever side its rounding lands on. Compare off the events.
    events = motion.event_times()
    gap = np.min(np.abs(times[:, None] - events[None, :]), axis=1)
    times = times[gap > np.maximum(1e-9, 8 * np.spacing(np.abs(times)))]
    exact = motion.evaluate(times)
    fast = np.array([motion.state_at(t) for t in times]).reshape(-1, 4).T
    scale = np.max(np.abs(exact if peaks is None else peaks), axis=1)
    scale[0] = max(scale[0], abs(motion.start_position), abs(motion.goal), 1.0)
    errors = np.abs(fast - exact)
    assert np.all(errors <= relative * scale[:, None]), np.max(errors, axis=1) / scale
