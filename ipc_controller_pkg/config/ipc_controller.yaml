# Parameters of the `ipc_controller` node (ros2 run ipc_controller_pkg ipc_controller --ros-args --params-file <this>).
ipc_controller:
  ros__parameters: {}
