# Benchmark of modes that change with the pose (`vibration-shaping scheduling-benchmark`).
#
# Each case is one rest-to-rest move of one joint, `start` -> `goal` (joint unit, m or rad),
# with the joint's limits (`max_velocity`, `max_acceleration`, `max_jerk`) and one mode whose
# frequency follows a schedule: at the scheduling position `positions[i]` the mode's
# frequency is `frequency_hz` x `scale[i]`, piecewise linear in between, clamped beyond the
# ends (core/schedule.py); `damping` is the mode's damping ratio. The scheduling position is
# the joint's own actuator position, unless the case has `scheduling`: then it is another
# joint's position (`start` -> `goal` with its own limits, a ruckig move that begins with this
# one). A method's settle time runs from the start of the move until the deflection stays
# within `tolerance` for good and the move (and the scheduling joint) has arrived, on the
# time-varying plant; it is reported as a ratio to the duration of ruckig's time-optimal move
# with the same limits.
#
# The frequency changes over the positions swept, (max f / min f - 1), cover 3 to 67 %;
# the cases are monotone (cranes, arms) and not (gantries: the mode dips mid-span, so start
# and end may be close while the middle is far; arm-7 peaks in the middle).
tolerance: 1.0e-4
cases:
  # crane: the hoist follows the trolley, rope length L linear in the trolley position;
  # sway f = sqrt(g / L) / (2 pi), tabulated at 5 points (v 0.5, a 1, j 4 unless noted)
  - {name: crane-1, start: 0, goal: 1, max_velocity: 0.5, max_acceleration: 1,
     max_jerk: 4, frequency_hz: 2.229, damping: 0.02,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.9759, 0.9535, 0.9325, 0.9129]}
  - {name: crane-2, start: 0, goal: 1, max_velocity: 0.5, max_acceleration: 1,
     max_jerk: 4, frequency_hz: 2.229, damping: 0.01,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.9325, 0.8771, 0.8305, 0.7906]}
  - {name: crane-3, start: 0, goal: 2, max_velocity: 0.5, max_acceleration: 1,
     max_jerk: 4, frequency_hz: 2.492, damping: 0.03,
     positions: [0.0000, 0.5000, 1.0000, 1.5000, 2.0000],
     scale: [1.0000, 0.8729, 0.7845, 0.7184, 0.6667]}
  - {name: crane-4, start: 0, goal: 1.5, max_velocity: 0.5, max_acceleration: 1,
     max_jerk: 4, frequency_hz: 1.662, damping: 0.02,
     positions: [0.0000, 0.3750, 0.7500, 1.1250, 1.5000],
     scale: [1.0000, 1.0690, 1.1547, 1.2649, 1.4142]}
  - {name: crane-5, start: 0, goal: 0.6, max_velocity: 0.8, max_acceleration: 1.5,
     max_jerk: 6, frequency_hz: 2.035, damping: 0.05,
     positions: [0.0000, 0.1500, 0.3000, 0.4500, 0.6000],
     scale: [1.0000, 0.9877, 0.9759, 0.9645, 0.9535]}
  - {name: crane-6, start: 0, goal: 2, max_velocity: 0.8, max_acceleration: 1.5,
     max_jerk: 6, frequency_hz: 2.665, damping: 0.02,
     positions: [0.0000, 0.5000, 1.0000, 1.5000, 2.0000],
     scale: [1.0000, 0.8944, 0.8165, 0.7559, 0.7071]}
  - {name: crane-7, start: 0, goal: 1.2, max_velocity: 0.8, max_acceleration: 1.5,
     max_jerk: 6, frequency_hz: 1.576, damping: 0.01,
     positions: [0.0000, 0.3000, 0.6000, 0.9000, 1.2000],
     scale: [1.0000, 1.0690, 1.1547, 1.2649, 1.4142]}
  - {name: crane-8, start: 0, goal: 1, max_velocity: 0.5, max_acceleration: 1,
     max_jerk: 4, frequency_hz: 2.229, damping: 0.05,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.8771, 0.7906, 0.7255, 0.6742]}
  # gantry: the carriage crosses the bridge, whose mode dips mid-span,
  # f(x) = f0 / sqrt(1 + r sin^2(pi x / span)) at 5 points (dip = 1 - 1/sqrt(1 + r))
  - {name: gantry-1, start: 0.1, goal: 0.9, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 4.2, damping: 0.02,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.8835, 0.8000, 0.8835, 1.0000]}
  - {name: gantry-2, start: 0, goal: 0.5, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 5.5, damping: 0.03,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.7707, 0.6500, 0.7707, 1.0000]}
  - {name: gantry-3, start: 0.2, goal: 1.3, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 3.3, damping: 0.05,
     positions: [0.0000, 0.3750, 0.7500, 1.1250, 1.5000],
     scale: [1.0000, 0.9461, 0.9000, 0.9461, 1.0000]}
  - {name: gantry-4, start: 0.5, goal: 1, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 4, damping: 0.02,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.8110, 0.7000, 0.8110, 1.0000]}
  - {name: gantry-5, start: 0, goal: 2, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 2.5, damping: 0.02,
     positions: [0.0000, 0.5000, 1.0000, 1.5000, 2.0000],
     scale: [1.0000, 0.8485, 0.7500, 0.8485, 1.0000]}
  - {name: gantry-6, start: 0.05, goal: 0.35, max_velocity: 1.5, max_acceleration: 5,
     max_jerk: 60, frequency_hz: 4.5, damping: 0.01,
     positions: [0.0000, 0.1500, 0.3000, 0.4500, 0.6000],
     scale: [1.0000, 0.9159, 0.8500, 0.9159, 1.0000]}
  - {name: gantry-7, start: 0, goal: 1, max_velocity: 1, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 5, damping: 0.02,
     positions: [0.0000, 0.2500, 0.5000, 0.7500, 1.0000],
     scale: [1.0000, 0.9794, 0.9600, 0.9794, 1.0000]}
  - {name: gantry-8, start: 0.9, goal: 0.1, max_velocity: 1.5, max_acceleration: 5,
     max_jerk: 60, frequency_hz: 3.8, damping: 0.03,
     positions: [0.0000, 0.3000, 0.6000, 0.9000, 1.2000],
     scale: [1.0000, 0.7276, 0.6000, 0.7276, 1.0000]}
  # arm, own position: a joint whose mode follows its own angle (a telescopic link, gravity
  # preload): piecewise-linear tables
  - {name: arm-1, start: 0, goal: 1, max_velocity: 1.5, max_acceleration: 4,
     max_jerk: 40, frequency_hz: 3.2, damping: 0.04,
     positions: [0.0000, 1.0000],
     scale: [1.0000, 0.7000]}
  - {name: arm-2, start: 0, goal: 0.5, max_velocity: 2, max_acceleration: 6,
     max_jerk: 80, frequency_hz: 6.5, damping: 0.05,
     positions: [0.0000, 0.5000],
     scale: [1.0000, 1.1000]}
  - {name: arm-3, start: 0, goal: 1.5, max_velocity: 1.2, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 2.5, damping: 0.02,
     positions: [0.0000, 1.5000],
     scale: [1.0000, 0.6000]}
  - {name: arm-4, start: 0, goal: 0.8, max_velocity: 3, max_acceleration: 12,
     max_jerk: 200, frequency_hz: 8.5, damping: 0.03,
     positions: [0.0000, 0.8000],
     scale: [1.0000, 0.9600]}
  - {name: arm-5, start: -0.6, goal: 0.6, max_velocity: 1.5, max_acceleration: 4,
     max_jerk: 40, frequency_hz: 4, damping: 0.02,
     positions: [-0.6000, 0.0000, 0.6000],
     scale: [1.0000, 1.2000, 1.2500]}
  - {name: arm-6, start: 0, goal: 2, max_velocity: 1.2, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 3, damping: 0.01,
     positions: [0.0000, 1.0000, 2.0000],
     scale: [1.0000, 0.8000, 0.6000]}
  - {name: arm-7, start: 0.5, goal: -0.5, max_velocity: 1.5, max_acceleration: 4,
     max_jerk: 40, frequency_hz: 5, damping: 0.03,
     positions: [-0.5000, 0.0000, 0.5000],
     scale: [0.8500, 1.0000, 0.8500]}
  - {name: arm-8, start: 0, goal: 1.2, max_velocity: 2, max_acceleration: 6,
     max_jerk: 80, frequency_hz: 6, damping: 0.02,
     positions: [0.0000, 0.6000, 1.2000],
     scale: [1.0000, 1.0800, 1.1200]}
  # fast axes
  - {name: fast-1, start: 0, goal: 0.3, max_velocity: 1, max_acceleration: 20,
     max_jerk: 1000, frequency_hz: 15, damping: 0.02,
     positions: [0.0000, 0.3000],
     scale: [1.0000, 0.8000]}
  - {name: fast-3, start: 0, goal: 0.25, max_velocity: 1, max_acceleration: 20,
     max_jerk: 1000, frequency_hz: 18, damping: 0.03,
     positions: [0.0000, 0.2500],
     scale: [1.0000, 1.0300]}
  - {name: fast-2, start: 0, goal: 0.2, max_velocity: 0.8, max_acceleration: 15,
     max_jerk: 600, frequency_hz: 12, damping: 0.05,
     positions: [0.0000, 0.2000],
     scale: [1.0000, 1.0600]}
  # arm, scheduled by the elbow: the shoulder's mode falls 30 % as the elbow extends from 0 to
  # 1.5 rad; the elbow moves (ruckig, its own limits) while the shoulder moves
  - {name: arm-elbow-1, start: 0, goal: 1, max_velocity: 1.2, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 2.5, damping: 0.02, positions: [0.0, 1.5], scale: [1.0, 0.7],
     scheduling: {start: 0.0, goal: 1.5, max_velocity: 2.0, max_acceleration: 6.0,
                  max_jerk: 80.0}}
  - {name: arm-elbow-2, start: 0, goal: 0.6, max_velocity: 1.5, max_acceleration: 4,
     max_jerk: 40, frequency_hz: 3.2, damping: 0.04, positions: [0.0, 1.5], scale: [1.0, 0.7],
     scheduling: {start: 1.5, goal: 0.0, max_velocity: 2.0, max_acceleration: 6.0,
                  max_jerk: 80.0}}
  - {name: arm-elbow-3, start: 0, goal: 1.5, max_velocity: 1.2, max_acceleration: 3,
     max_jerk: 30, frequency_hz: 2.5, damping: 0.03, positions: [0.0, 1.5], scale: [1.0, 0.7],
     scheduling: {start: 0.3, goal: 1.2, max_velocity: 1.0, max_acceleration: 3.0,
                  max_jerk: 30.0}}
  - {name: arm-elbow-4, start: 0, goal: 0.4, max_velocity: 1.5, max_acceleration: 4,
     max_jerk: 40, frequency_hz: 3.2, damping: 0.02, positions: [0.0, 1.5],
     scale: [1.0, 0.75], scheduling: {start: 0.0, goal: 1.5, max_velocity: 0.6,
                                      max_acceleration: 2.0, max_jerk: 20.0}}
