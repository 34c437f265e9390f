<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>prefmpc_plant</name>
  <version>0.1.0</version>
  <description>Plants (linear models, MuJoCo plants, a user's own), the plant registry and the plant simulator node.</description>
  <maintainer email="maintainers@prefmpc.dev">prefmpc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>prefmpc_common</exec_depend>
  <exec_depend>prefmpc_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
