"""
CPU affinity of a whole process: the real-time practice of giving the stream a core of its own.

ROS-free (the planner process uses it too). Linux sets the affinity per thread, and a thread
inherits its creator's: `pin_process` sets it for every thread the process has now, so the
threads it starts later (the middleware's, the planner's reader) follow.
"""
import os
from typing import Collection, FrozenSet, Sequence


_USABLE = frozenset(os.sched_getaffinity(0))  # (read before any pinning of this process)


def usable_cpus() -> FrozenSet[int]:
    """Return the CPUs this process could run on before it pinned itself."""
    return _USABLE


def check_cpus(cpus: Sequence[int]) -> str:
    """Return why `cpus` (CPU numbers) cannot be pinned to, or ''."""
    if not all(isinstance(cpu, int) and cpu >= 0 for cpu in cpus):
        return f'must list CPU numbers (integers >= 0), got {list(cpus)!r}'
    if len(set(cpus)) != len(cpus):
        return f'lists a CPU twice: {list(cpus)}'
    unusable = sorted(set(cpus) - usable_cpus())
    if unusable:
        return (f'CPU(s) {unusable} not usable here (usable: '
                f'{sorted(usable_cpus())})')
    return ''


def pin_process(cpus: Collection[int]) -> None:
    """Run every thread of this process on `cpus` from now on (empty: leave them as they are)."""
    if not cpus:
        return
    for task in os.listdir('/proc/self/task'):
        try:
            os.sched_setaffinity(int(task), set(cpus))
        except ProcessLookupError:  # (a thread that has just ended)
            pass
