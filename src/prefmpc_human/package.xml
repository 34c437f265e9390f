<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>prefmpc_human</name>
  <version>0.1.0</version>
  <description>A person in the loop: the human labelling node, its web page, terminal prompt and the label command.</description>
  <maintainer email="maintainers@prefmpc.dev">prefmpc maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>prefmpc_common</exec_depend>
  <exec_depend>prefmpc_msgs</exec_depend>
  <exec_depend>prefmpc_plant</exec_depend>
  <exec_depend>prefmpc_learner</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- from PyPI (no rosdep keys): starlette, uvicorn, plotly (its bundled plotly.min.js), plotext -->

  <test_depend>python3-pytest</test_depend>
  <!-- from PyPI: selenium, httpx; Debian: chromium, chromium-driver -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
