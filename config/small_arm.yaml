# A small 4-joint arm with flexible links and joints (positions in rad).
#
# The `/**` section is the joint description shared by both nodes: names, vibration modes
# (parallel arrays frequencies_hz / damping_ratios, one entry per mode) and kinematic limits.
# Node-specific sections override it: the simulator's plant is deliberately a little off the
# model the generator plans with (the usual situation: an identified model is never exact).
#
# Write every double with a decimal point (1.0, not 1): `[1, 2]` is an integer array and is
# refused for a double-array parameter.
#
# Run:  ros2 run vibration_shaping_ros trajectory_generator --ros-args \
#           --params-file config/small_arm.yaml
/**:
  ros__parameters:
    joint_names: [shoulder_pan, shoulder_lift, elbow, wrist]
    joints:
      shoulder_pan:
        frequencies_hz: [3.2]
        damping_ratios: [0.04]
        max_velocity: 1.5
        max_acceleration: 4.0
        max_jerk: 40.0
        min_position: -3.0
        max_position: 3.0
      shoulder_lift:
        # the arm's first bending mode and a second, better damped one
        frequencies_hz: [2.5, 9.8]
        damping_ratios: [0.02, 0.06]
        max_velocity: 1.2
        max_acceleration: 3.0
        max_jerk: 30.0
        min_position: -2.0
        max_position: 2.0
      elbow:
        frequencies_hz: [6.5]
        damping_ratios: [0.05]
        max_velocity: 2.0
        max_acceleration: 6.0
        max_jerk: 80.0
        min_position: -2.6
        max_position: 2.6
      wrist:
        frequencies_hz: [17.0]
        damping_ratios: [0.08]
        max_velocity: 3.0
        max_acceleration: 12.0
        max_jerk: 200.0
        min_position: -3.1
        max_position: 3.1

/**/trajectory_generator:
  ros__parameters:
    rate_hz: 500.0
    profile: damped_jerk
    shaper: zv
    initial_positions: [0.0, 0.0, 0.0, 0.0]
    # used by profile auto: settle tolerance (rad) and the frequency error it must tolerate
    # (the simulated plant below is 2 to 4 % off this model)
    auto_tolerance: 0.0001
    auto_uncertainty: 0.05
    # how the joints of a goal move together: none (each as fast as it can), time (those
    # from rest arrive together), phase (on the straight line in joint space, one filter chain
    # holding every mode of the goal's joints; not with profile auto)
    synchronization: none
    # real-time use: the stream and the planner on CPUs of their own, e.g. stream_cpus: [0]
    # and planner_cpus: [1] (empty, the default: where the OS puts them)

/**/flexible_axis_sim:
  ros__parameters:
    # The "real" plant: frequencies about 4 % off the planning model, damping a bit higher.
    joints:
      shoulder_pan:
        frequencies_hz: [3.1]
        damping_ratios: [0.045]
      shoulder_lift:
        frequencies_hz: [2.4, 10.2]
        damping_ratios: [0.025, 0.07]
      elbow:
        frequencies_hz: [6.3]
        damping_ratios: [0.06]
      wrist:
        frequencies_hz: [17.6]
        damping_ratios: [0.09]
