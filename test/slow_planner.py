"""
A planner process that takes SECONDS longer for every PlanRequest (for test_goal_storm.py).

    python slow_planner.py SECONDS LOG FD PARENT_PID

Runs the trajectory_generator's planner process (nodes/planner_process.py) unchanged, except
that PlanningService.plan first sleeps SECONDS (counted in the reply's planning time), and
appends a line "received replied" (the
monotonic clock, s) per PlanRequest to the file LOG.
"""
from dataclasses import replace
import sys
import time

from vibration_shaping_ros.nodes import planner_process


def main(argv):
    delay, log = float(argv[0]), argv[1]
    original = planner_process.PlanningService.plan

    def slow(service, request):
        received = time.monotonic()
        time.sleep(delay)
        reply = replace(original(service, request), seconds=time.monotonic() - received)
        with open(log, 'a') as stream:
            stream.write(f'{received!r} {time.monotonic()!r}\n')
        return reply

    planner_process.PlanningService.plan = slow
    return planner_process.main(argv[2:])


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
