<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fsp_interfaces</name>
  <version>0.4.0</version>
  <description>
    The action and service of the flexible Stewart platform's controller (fsp_ros): MoveTo, a
    limited move of the pivot frame to a target pose with feedback and a result code, and
    CheckPose, whether a pose or a sequence of poses is reachable and which limit stops it.
  </description>
  <maintainer email="maintainers@fsp-ros.org">fsp_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <!-- The action's goal, result and feedback services and the status topic. -->
  <exec_depend>action_msgs</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
