<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hand_sim_pkg</name>
  <version>0.1.0</version>
  <description>MuJoCo simulation of the hand and the grasped object: publishes joint states, contacts, object pose and /clock; consumes effort commands and external wrenches.</description>
  <maintainer email="maintainer@example.com">IPC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ipc_core</exec_depend>
  <exec_depend>ipc_ros_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip dependencies without a rosdep key: mujoco (pinned in the repository's
       requirements.txt; `pip install -r requirements.txt`, or `make venv`). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
