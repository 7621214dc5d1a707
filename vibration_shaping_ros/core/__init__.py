"""
ROS-free core of the package.

Modes and limits, references, filters and shapers, the shaped motion, the flexible-axis model
and the metrics.
"""
