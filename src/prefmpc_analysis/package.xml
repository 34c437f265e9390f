<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>prefmpc_analysis</name>
  <version>0.1.0</version>
  <description>Reads prefmpc MCAP recordings: tables, the learning-run report, and replay with /clock.</description>
  <maintainer email="maintainers@prefmpc.dev">prefmpc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>prefmpc_common</exec_depend>
  <exec_depend>prefmpc_learner</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tabulate</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- the tests write recordings with prefmpc_bringup's BagWriter; not a test_depend: bringup
       depends on this package (its prefmpc command), and colcon refuses a cycle -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
