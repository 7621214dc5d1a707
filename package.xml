<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vibration_shaping_ros</name>
  <version>0.1.0</version>
  <description>
    Vibration-free point-to-point motion for flexible joints: limit-respecting reference
    profiles (trapezoid, cubic, quintic, jerk-limited, damped-jerk, ruckig) passed through
    exact linear filter chains (input shapers ZV to 3-hump EI), streamed as
    trajectory_msgs/JointTrajectory, with a flexible-axis simulator node.
  </description>
  <maintainer email="maintainers@vibration-shaping-ros.example.org">vibration_shaping_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- the command-line tool: figures (matplotlib), benchmark case file (yaml) -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- launch/vibration_shaping.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- ruckig (the Python bindings, PyPI package "ruckig") is a pip dependency: the
       rosdistro rosdep database checked when this file was written has no python3-ruckig
       (nor ruckig-pip) key, and the ROS "ruckig" package is the C++ library. Install it
       with "pip install ruckig" (requirements.txt does). -->
  <!-- Recordings (tools/recording.py, `vibration-shaping identify`, the demo's demo.mcap):
       the PyPI packages rosbags (reading rosbag2 folders and .mcap files) and mcap (writing
       .mcap), pure Python; pip dependencies like ruckig (requirements.txt installs them; no
       rosdep key was checked for them). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
