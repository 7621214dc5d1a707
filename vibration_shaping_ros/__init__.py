"""vibration_shaping_ros: vibration-free motion for flexible joints (core + ROS 2 nodes)."""

__version__ = '0.1.0'
