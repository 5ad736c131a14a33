# Parameters of the `ipc_controller` node
#   python -m ipc_controller_pkg.ipc_controller_node --ros-args --params-file ipc_controller_pkg/config/ipc_controller.yaml
# The gains are not set here: they take the core defaults of the hand
# (ipc_core.loop.runner.controller_config_for: the thesis's section 4.2 gains, carried over by
# the hand's scales for another hand, docs/units.md), which is what the equivalence tests rely
# on; a gain written here would apply to every hand. Every gain can be changed at run time
# and is validated by ipc_core.ControllerConfig (a bad value is rejected with the reason).
# /**/ipc_controller: this node under any namespace (a plain `ipc_controller:` key matches only the root's)
/**/ipc_controller:
  ros__parameters:
    use_sim_time: true
    hand: thesis
    # the object of the initial grasp: not set here, so the hand's default object (as
    # hand_sim's); object_shape, object_size, object_model_mass set it (as hand_sim's
    # object_shape, object_size, object_mass)
    mode: ipc_if                       # ipc | ipc_if
    gravity_compensation: false
    scenario: ""                       # play a built-in scenario's pose steps (rotz, demo, ...)
    compensation_on_at: -1.0
    normals_timeout: 0.05              # [s] wall
    first_normals_timeout: 5.0         # [s] wall, at the first state of a run
    sensor_pairing: latest             # latest (real time, a real hand) | exact (lockstep; the launcher sets it)
    sensor_max_age: 0.1                # [s] latest: the oldest normals still paired with a state
    state_timeout: 0.5                 # [s] wall: no joint state for this long -> safe_command
    safe_command: gravity_hold         # gravity_hold | zero | none (lockstep; the launcher sets it)
    object_feedback: false             # true: subscribe hand_sim/object_pose (a tracker) and put the impedance on the object
    diagnostics_every: 1
    markers_every: 50
    rt_priority: 0              # SCHED_FIFO priority once started (0 = normal; docs/performance.md "Real-time priority")
