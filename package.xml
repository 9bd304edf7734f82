<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fsp_ros</name>
  <version>0.4.0</version>
  <description>
    Inverse kinematics with piezo compensation, forward kinematics (Levenberg-Marquardt network
    refined by Newton steps), load simulation and saturation monitoring for a flexible Stewart
    platform, as rclpy nodes; the platform model published as platform_description, RViz markers
    of the live platform, runs recorded as ROS 2 MCAP bags.
  </description>
  <maintainer email="maintainers@fsp-ros.org">fsp_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run dependencies: exactly what the node executables import (a unit test checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- ik_node's target_trajectory (MultiDOFJointTrajectory). -->
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- The controller's MoveTo action and CheckPose service (fsp_interfaces/ in this repository). -->
  <exec_depend>fsp_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- fk_node trains its network in torch when no cached model exists. -->
  <exec_depend>python3-torch</exec_depend>

  <!-- The tools (python -m fsp_ros report / bench / demo) and the tests. -->
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-matplotlib</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>rosgraph_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
