"""ROS 2 nodes of hmp_ros: thin rclpy shells around the ROS-free core."""
