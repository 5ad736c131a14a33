<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipc_core</name>
  <version>0.1.0</version>
  <description>
    Core library of the object-level impedance controller (IPC) for a multi-finger hand:
    hand and object models, kinematics, MuJoCo simulation, controllers and analysis.
    Pure numpy + MuJoCo; it never imports rclpy or any *_msgs package.
  </description>
  <maintainer email="maintainer@example.com">IPC maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- hand files (ipc_core.model.hand_file) -->
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip dependencies without a rosdep key: mujoco, llvmlite (numba's compiler, imported
       to find MuJoCo's library for the compiled tick), imageio_ffmpeg (the grasp videos'
       encoder, wheel package imageio-ffmpeg), pinned in the repository's
       requirements.txt; `pip install -r requirements.txt`, or `make venv`. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
