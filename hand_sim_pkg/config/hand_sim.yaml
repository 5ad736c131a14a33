# Parameters of the `hand_sim` node
#   python -m hand_sim_pkg.hand_sim_node --ros-args --params-file hand_sim_pkg/config/hand_sim.yaml
#   ros2 run hand_sim_pkg hand_sim --ros-args --params-file <install>/share/hand_sim_pkg/config/hand_sim.yaml
# /**/hand_sim: this node under any namespace (a plain `hand_sim:` key matches only the root's)
/**/hand_sim:
  ros__parameters:
    hand: thesis                # a shipped hand (thesis, thesis3, dlr_hand2, tripod) or a hand file path (read-only)
    # the object: not set here, so the hand's default object (its hand file's `object:`;
    # the thesis's sphere r 0.27, 0.8 kg for the thesis hand); to set one, e.g.
    #   object_shape: box           # sphere | cylinder | box (read-only); "" = the hand's
    #   object_size: [0.2, 0.25, 0.3]  # half sizes: sphere (r,), cylinder (r, half_h), box (hx, hy, hz)
    #   object_mass: 0.7            # [kg]; 0 = the hand's default object's
    #   object_friction: 1.0        # 0 = the hand's default object's
    timestep: 0.0               # [s]; 0 = the hand's default (656.25 us, thesis Table 4.2)
    mode: lockstep              # lockstep | realtime
    speed_factor: 1.0           # realtime: sim seconds per wall second
    state_rate: 0.0             # realtime: /joint_states per sim second [Hz]; 0 = every step
    command_timeout: 0.5        # watchdog [s] (wall time)
    handshake_period: 0.2       # lockstep: re-publish state 0 until the first command [s]
    # not set here, so the hand's defaults (carried over by its scales, docs/units.md):
    #   watchdog_kp, watchdog_kd: the watchdog's joint hold PD (+ MuJoCo bias forces + the
    #     last grasp forces); 1000 N m/rad, 20 N m s/rad on the thesis hand
    #   command_max_age: realtime, the oldest command applied [sim s]; 0.05 on the thesis hand
    object_gravity: false       # switchable at run time (ros2 param set / set_parameters)
    scenario: ""                # built-in scenario whose gravity_on_at event to apply
    gravity_on_at: -1.0         # [s], < 0 never
    wrench_lockstep: false      # lockstep: wait for the wrench stamped t_k too
    max_sim_time: 0.0           # exit after this sim time [s], 0 = forever
    start_paused: false
    trajectory_file: ""         # npz of (t, object pos, quat, q, qd) per state, at exit
    stats_file: ""              # json run statistics (rtf, rate, late steps, trips), at exit
    rt_priority: 0              # SCHED_FIFO priority once started (0 = normal; docs/performance.md "Real-time priority")
