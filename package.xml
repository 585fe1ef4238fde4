<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jerk_planner</name>
  <version>0.1.0</version>
  <description>
    Jerk-optimal actuator trajectories for Stewart platforms and any joint-space robot:
    cubic splines with two virtual knots whose intervals are chosen by SQP under velocity,
    acceleration, jerk and execution-time limits, a planner node, a mock servo that logs
    to MCAP, and bag replay analysis.
  </description>
  <maintainer email="jerk-planner@example.com">jerk_planner developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- casadi, mcap, mcap-ros2-support, rosbags and threadpoolctl have no rosdep keys that
       this package relies on: README, "On a machine with ROS 2 installed", installs them
       with pip. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
