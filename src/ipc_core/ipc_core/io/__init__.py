"""Message-free interfaces: the contacts record, cloud layouts, input checks and health
counters (what the ROS nodes encode and decode, without rclpy)."""
