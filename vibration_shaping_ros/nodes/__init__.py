"""ROS 2 adapters of the core: parameters, the trajectory generator and the axis simulator."""
