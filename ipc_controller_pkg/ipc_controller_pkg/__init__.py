"""ROS 2 node package `ipc_controller_pkg`: thin adapter around ipc_core (node `ipc_controller`)."""
