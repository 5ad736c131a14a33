"""ROS 2 node package `disturbance_pkg`: thin adapter around ipc_core (node `disturbance`)."""
