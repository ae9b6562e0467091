"""ROS messages <-> numpy without rclpy: the CDR codec of the hot topics."""
