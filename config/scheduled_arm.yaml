# The example arm with a pose-dependent plant: shoulder_lift's first mode falls 30 % as the
# elbow extends to either end of its range (the inertia the shoulder drives grows). Give it to
# both nodes after the arm's own file (the later file wins):
#
#   ros2 run vibration_shaping_ros flexible_axis_sim --ros-args \
#       --params-file config/small_arm.yaml --params-file config/scheduled_arm.yaml
#   ros2 run vibration_shaping_ros trajectory_generator --ros-args \
#       --params-file config/small_arm.yaml --params-file config/scheduled_arm.yaml
#
# The simulator's plant follows the schedule; the generator plans shoulder_lift for it: with
# the arm's profile damped_jerk and shaper zv, each phase tuned to the modes where it happens
# (the elbow's position from its motion: README, "Modes that change with the pose").
/**:
  ros__parameters:
    joints:
      shoulder_lift:
        frequency_scale_joint: elbow
        frequency_scale_positions: [-2.6, 0.0, 2.6]     # elbow (rad)
        # positions x modes (row-major): the first mode x 0.7 at the ends (2.5 Hz in the
        # model, 2.4 Hz in the simulated plant), the second unchanged
        frequency_scale_factors: [0.7, 1.0, 1.0, 1.0, 0.7, 1.0]
