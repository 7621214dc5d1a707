"""ROS-free core: modes and limits, references, filters and shapers, the shaped motion,
the flexible-axis model and the metrics."""
