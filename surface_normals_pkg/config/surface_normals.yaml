# Parameters of the `surface_normals` node
#   python -m surface_normals_pkg.surface_normals_node --ros-args --params-file surface_normals_pkg/config/surface_normals.yaml
# /**/surface_normals: this node under any namespace (a plain `surface_normals:` key matches only the root's)
/**/surface_normals:
  ros__parameters:
    use_sim_time: true
    hand: thesis
    source: contacts            # contacts (/hand_sim/contacts) | geometry (object pose + shape)
    # geometry source: the object's shape; not set here, so the hand's default object (as
    # hand_sim's); object_shape, object_size set it (as hand_sim's)
    hold_time: 0.05             # keep a vanished finger's last normal for [s]
    noise_std: 0.0              # angular noise [rad]
    seed: 0
    sensor_pairing: latest      # geometry: object pose with the joint state: latest (within sensor_max_age) | exact (lockstep)
    sensor_max_age: 0.1         # [s]
    rt_priority: 0              # SCHED_FIFO priority once started (0 = normal; docs/performance.md "Real-time priority")
