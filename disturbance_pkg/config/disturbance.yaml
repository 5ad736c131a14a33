# Parameters of the `disturbance` node (ros2 run disturbance_pkg disturbance --ros-args --params-file <this>).
disturbance:
  ros__parameters: {}
