"""
A planner process whose core refuses the first REFUSALS replans (for test_goal_storm.py).

    python refusing_planner.py REFUSALS FD PARENT_PID

Runs the trajectory_generator's planner process (nodes/planner_process.py) unchanged, except
that ShapedMotion.replanned raises RuntimeError, as the core does when no replan holds the
limits, for the first REFUSALS calls.
"""
import sys

from vibration_shaping_ros.core.shaped_motion import ShapedMotion
from vibration_shaping_ros.nodes import planner_process


def main(argv):
    refusals = [int(argv[0])]
    original = ShapedMotion.replanned

    def refusing(motion, time, goal):
        if refusals[0] > 0:
            refusals[0] -= 1
            raise RuntimeError(f'no replan to {goal} holds the limits')
        return original(motion, time, goal)

    ShapedMotion.replanned = refusing
    return planner_process.main(argv[1:])


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
