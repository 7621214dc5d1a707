# Settle-time benchmark of vibration_shaping_ros (`vibration-shaping benchmark`).
#
# Each case is one rest-to-rest move of one joint with one vibration mode: `distance` (joint
# unit, m or rad), the joint's limits (`max_velocity`, `max_acceleration`, `max_jerk`, in unit/s,
# unit/s^2, unit/s^3) and the mode (`frequency_hz`, `damping` ratio). A method's settle time is
# measured from the start of the move until the deflection stays within `tolerance` (joint
# unit; 1e-4 = 0.1 mm) and the move has arrived; it is reported as a ratio to the duration of
# ruckig's time-optimal move with the same limits. `uncertainty` is the relative error of the
# mode frequency for the robustness columns (plant at 1 - u and 1 + u times the model, worst of
# the two).
#
# The cases come in four families of machines, each with moves of several lengths:
#   crane   slow, long-reach axes, first mode 1.5-2.7 Hz;
#   gantry  cartesian axes, 2.5-5.5 Hz;
#   arm     robot joints (rad), 3.2-8.5 Hz;
#   fast    small stiff axes, 10-20 Hz.
# Ranges covered: modes 1.5 to 20 Hz, damping 0.01 to 0.2, tolerance 1e-4.
#
# No case lets ruckig cancel the mode by accident. A rest-to-rest ruckig move is a step through
# boxes of D/v, v/a and a/j (v, a the peaks it reaches), so its undamped residual is
#   R = D |sinc(f D/v) sinc(f v/a) sinc(f a/j)|        (numpy sinc, THEORY.md section 5).
# The benchmark prints R / tolerance and the ratio of |sinc sinc sinc| to its envelope
# prod min(1, 1/(pi x)) for every case ("ruckig R/tol" and "sinc/envelope" columns); each case
# here has a ratio of at least 0.2 (a factor near a zero of a sinc gives a ratio near 0) and
# R / tolerance of at least 10 (otherwise ruckig alone would settle when it arrives).
tolerance: 1.0e-4
uncertainty: 0.1
cases:
  # crane: v 0.5, a 1, j 4
  - {name: crane-1, distance: 0.4, max_velocity: 0.5, max_acceleration: 1.0, max_jerk: 4.0,
     frequency_hz: 1.5, damping: 0.02}
  - {name: crane-2, distance: 0.4, max_velocity: 0.5, max_acceleration: 1.0, max_jerk: 4.0,
     frequency_hz: 2.7, damping: 0.05}
  - {name: crane-3, distance: 1.0, max_velocity: 0.5, max_acceleration: 1.0, max_jerk: 4.0,
     frequency_hz: 1.8, damping: 0.01}
  - {name: crane-4, distance: 1.0, max_velocity: 0.5, max_acceleration: 1.0, max_jerk: 4.0,
     frequency_hz: 2.7, damping: 0.1}
  - {name: crane-5, distance: 2.0, max_velocity: 0.5, max_acceleration: 1.0, max_jerk: 4.0,
     frequency_hz: 2.7, damping: 0.03}
  # crane: v 0.8, a 1.5, j 6
  - {name: crane-6, distance: 0.3, max_velocity: 0.8, max_acceleration: 1.5, max_jerk: 6.0,
     frequency_hz: 2.2, damping: 0.05}
  - {name: crane-7, distance: 1.2, max_velocity: 0.8, max_acceleration: 1.5, max_jerk: 6.0,
     frequency_hz: 1.5, damping: 0.1}
  - {name: crane-8, distance: 1.2, max_velocity: 0.8, max_acceleration: 1.5, max_jerk: 6.0,
     frequency_hz: 2.2, damping: 0.02}
  # gantry: v 1, a 3, j 30
  - {name: gantry-1, distance: 0.2, max_velocity: 1.0, max_acceleration: 3.0, max_jerk: 30.0,
     frequency_hz: 2.5, damping: 0.15}
  - {name: gantry-2, distance: 0.2, max_velocity: 1.0, max_acceleration: 3.0, max_jerk: 30.0,
     frequency_hz: 5.5, damping: 0.03}
  - {name: gantry-3, distance: 0.6, max_velocity: 1.0, max_acceleration: 3.0, max_jerk: 30.0,
     frequency_hz: 4.2, damping: 0.02}
  - {name: gantry-4, distance: 1.5, max_velocity: 1.0, max_acceleration: 3.0, max_jerk: 30.0,
     frequency_hz: 4.2, damping: 0.08}
  - {name: gantry-5, distance: 1.5, max_velocity: 1.0, max_acceleration: 3.0, max_jerk: 30.0,
     frequency_hz: 5.5, damping: 0.2}
  # gantry: v 1.5, a 5, j 60
  - {name: gantry-6, distance: 0.1, max_velocity: 1.5, max_acceleration: 5.0, max_jerk: 60.0,
     frequency_hz: 3.3, damping: 0.05}
  - {name: gantry-7, distance: 0.5, max_velocity: 1.5, max_acceleration: 5.0, max_jerk: 60.0,
     frequency_hz: 4.2, damping: 0.1}
  - {name: gantry-8, distance: 1.0, max_velocity: 1.5, max_acceleration: 5.0, max_jerk: 60.0,
     frequency_hz: 2.5, damping: 0.03}
  - {name: gantry-9, distance: 1.0, max_velocity: 1.5, max_acceleration: 5.0, max_jerk: 60.0,
     frequency_hz: 5.5, damping: 0.01}
  # arm: v 1.5, a 4, j 40 (rad)
  - {name: arm-1, distance: 0.8, max_velocity: 1.5, max_acceleration: 4.0, max_jerk: 40.0,
     frequency_hz: 4.5, damping: 0.04}
  - {name: arm-2, distance: 0.8, max_velocity: 1.5, max_acceleration: 4.0, max_jerk: 40.0,
     frequency_hz: 6.5, damping: 0.1}
  - {name: arm-3, distance: 1.5, max_velocity: 1.5, max_acceleration: 4.0, max_jerk: 40.0,
     frequency_hz: 3.2, damping: 0.2}
  - {name: arm-4, distance: 0.3, max_velocity: 1.5, max_acceleration: 4.0, max_jerk: 40.0,
     frequency_hz: 6.5, damping: 0.02}
  # arm: v 2, a 6, j 80
  - {name: arm-5, distance: 0.2, max_velocity: 2.0, max_acceleration: 6.0, max_jerk: 80.0,
     frequency_hz: 3.2, damping: 0.1}
  - {name: arm-6, distance: 0.6, max_velocity: 2.0, max_acceleration: 6.0, max_jerk: 80.0,
     frequency_hz: 4.5, damping: 0.05}
  - {name: arm-7, distance: 0.6, max_velocity: 2.0, max_acceleration: 6.0, max_jerk: 80.0,
     frequency_hz: 6.5, damping: 0.15}
  - {name: arm-8, distance: 1.2, max_velocity: 2.0, max_acceleration: 6.0, max_jerk: 80.0,
     frequency_hz: 4.5, damping: 0.01}
  # arm: v 3, a 12, j 200
  - {name: arm-9, distance: 0.1, max_velocity: 3.0, max_acceleration: 12.0, max_jerk: 200.0,
     frequency_hz: 4.5, damping: 0.08}
  - {name: arm-10, distance: 0.4, max_velocity: 3.0, max_acceleration: 12.0, max_jerk: 200.0,
     frequency_hz: 8.5, damping: 0.03}
  - {name: arm-11, distance: 1.0, max_velocity: 3.0, max_acceleration: 12.0, max_jerk: 200.0,
     frequency_hz: 6.5, damping: 0.05}
  - {name: arm-12, distance: 1.0, max_velocity: 3.0, max_acceleration: 12.0, max_jerk: 200.0,
     frequency_hz: 4.5, damping: 0.12}
  # fast: v 0.5, a 10, j 500
  - {name: fast-1, distance: 0.01, max_velocity: 0.5, max_acceleration: 10.0, max_jerk: 500.0,
     frequency_hz: 10.0, damping: 0.05}
  - {name: fast-2, distance: 0.05, max_velocity: 0.5, max_acceleration: 10.0, max_jerk: 500.0,
     frequency_hz: 13.0, damping: 0.02}
  - {name: fast-3, distance: 0.2, max_velocity: 0.5, max_acceleration: 10.0, max_jerk: 500.0,
     frequency_hz: 16.5, damping: 0.1}
  # fast: v 1, a 20, j 1000
  - {name: fast-4, distance: 0.02, max_velocity: 1.0, max_acceleration: 20.0, max_jerk: 1000.0,
     frequency_hz: 16.5, damping: 0.03}
  - {name: fast-5, distance: 0.1, max_velocity: 1.0, max_acceleration: 20.0, max_jerk: 1000.0,
     frequency_hz: 13.0, damping: 0.2}
  - {name: fast-6, distance: 0.02, max_velocity: 1.0, max_acceleration: 20.0, max_jerk: 1000.0,
     frequency_hz: 20.0, damping: 0.01}
  - {name: fast-7, distance: 0.3, max_velocity: 1.0, max_acceleration: 20.0, max_jerk: 1000.0,
     frequency_hz: 13.0, damping: 0.05}
