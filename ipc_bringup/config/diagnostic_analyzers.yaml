# diagnostic_aggregator analyzers of the IPC node graph: one GenericAnalyzer per node under
# "IPC hand", so that rqt_robot_monitor shows each node's status and the worst of them.
#
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file \
#     $(ros2 pkg prefix ipc_bringup)/share/ipc_bringup/config/diagnostic_analyzers.yaml
#
# Each node publishes one status on /diagnostics, named after the node (under a namespace:
# "left/hand_sim"), with hardware_id = the hand's name. 'contains' matches both forms.
# Levels: ERROR while the joints are held (hand_sim's command watchdog, the controller's
# hold) and once after a divergence; WARN while an input is degraded (normals held, IPC
# springs, lost contact, near slip) and once after rejected messages (docs/failure_behaviour.md).
analyzers:
  ros__parameters:
    path: IPC hand
    hand_sim:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Simulator (hand_sim)
      contains: [ 'hand_sim' ]
      timeout: 5.0
    surface_normals:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Surface normals (surface_normals)
      contains: [ 'surface_normals' ]
      timeout: 5.0
    disturbance:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Disturbance (disturbance)
      contains: [ 'disturbance' ]
      timeout: 5.0
    ipc_controller:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Controller (ipc_controller)
      contains: [ 'ipc_controller' ]
      timeout: 5.0
