"""ROS 2 node wrappers (the only part of allan_ros that imports rclpy)."""
