<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>prefmpc_common</name>
  <version>0.1.0</version>
  <description>The layer every prefmpc node stands on: topic and service names (without rclpy), QoS profiles, the node base class, spin and parameter helpers, the durable log, the message-class lookup.</description>
  <maintainer email="maintainers@prefmpc.dev">prefmpc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
