"""ROS 2 node package `surface_normals_pkg`: adapter around ipc_core (node `surface_normals`)."""
