# The example arm with a pose-dependent plant: shoulder_lift's first mode falls 30 % as the
# elbow extends to either end of its range (the inertia the shoulder drives grows). Give it to
# the simulator after the arm's own file (the later file wins):
#
#   ros2 run vibration_shaping_ros flexible_axis_sim --ros-args \
#       --params-file config/small_arm.yaml --params-file config/scheduled_arm.yaml
#
# The trajectory generator does not read schedules yet (it plans on frequencies_hz); the
# command line plans for them (`plan`/`compare --frequency-scale`, `scheduling-benchmark`).
/**/flexible_axis_sim:
  ros__parameters:
    joints:
      shoulder_lift:
        frequency_scale_joint: elbow
        frequency_scale_positions: [-2.6, 0.0, 2.6]     # elbow (rad)
        # positions x modes (row-major): the 2.4 Hz mode x 0.7 at the ends, 10.2 Hz unchanged
        frequency_scale_factors: [0.7, 1.0, 1.0, 1.0, 0.7, 1.0]
