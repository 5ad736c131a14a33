"""What the project's four ROS 2 nodes share (kept out of ipc_core, which never imports rclpy)."""
