# Parameters of the `disturbance` node
#   python -m disturbance_pkg.disturbance_node --ros-args --params-file disturbance_pkg/config/disturbance.yaml
# /**/disturbance: this node under any namespace (a plain `disturbance:` key matches only the root's)
/**/disturbance:
  ros__parameters:
    use_sim_time: true
    hand: thesis
    scenario: ""                # take the profile of a built-in scenario (e.g. staircase)
    kind: none                  # none | step | impulse | sine | staircase
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # fx fy fz [N] tx ty tz [N m] (step/impulse/sine)
    start: 0.0                  # [s]
    duration: 0.01              # impulse length [s]
    frequency: 1.0              # sine [Hz]
    force_step: 20.0            # staircase increments (thesis 4.4)
    torque_step: 3.0
    step_time: 0.7
    steps_per_axis: 3
    rest_time: 0.7
    frame_id: world             # world/palm or object
