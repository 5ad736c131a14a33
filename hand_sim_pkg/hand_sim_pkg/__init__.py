"""ROS 2 node package `hand_sim_pkg`: thin adapter around ipc_core (node `hand_sim`)."""
