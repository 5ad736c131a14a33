<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipc_bringup</name>
  <version>0.1.0</version>
  <description>Launcher of the IPC node graph (start, stop, lockstep handshake), its rosbag2 recorder and bag reader, the lockstep benchmark and the ROS backend of the experiments.</description>
  <maintainer email="maintainer@example.com">IPC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ipc_core</exec_depend>
  <exec_depend>ipc_ros_common</exec_depend>
  <exec_depend>hand_sim_pkg</exec_depend>
  <exec_depend>surface_normals_pkg</exec_depend>
  <exec_depend>disturbance_pkg</exec_depend>
  <exec_depend>ipc_controller_pkg</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags (bag writer and reader) is a PyPI package without a rosdep key: requirements.txt -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
