# Parameters of the `hand_sim` node (ros2 run hand_sim_pkg hand_sim --ros-args --params-file <this>).
hand_sim:
  ros__parameters: {}
