# Parameters of the `surface_normals` node (ros2 run surface_normals_pkg surface_normals --ros-args --params-file <this>).
surface_normals:
  ros__parameters: {}
