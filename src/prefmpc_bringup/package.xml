<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>prefmpc_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the prefmpc graph: the prefmpc command, parameters, launch files and the MCAP recorder.</description>
  <maintainer email="maintainers@prefmpc.dev">prefmpc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>prefmpc_common</exec_depend>
  <exec_depend>prefmpc_msgs</exec_depend>
  <exec_depend>prefmpc_plant</exec_depend>
  <exec_depend>prefmpc_mpc</exec_depend>
  <exec_depend>prefmpc_learner</exec_depend>
  <exec_depend>prefmpc_human</exec_depend>
  <exec_depend>prefmpc_analysis</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
