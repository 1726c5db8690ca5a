"""`underact`: ros2cli-style introspection verbs over rclpy, for hosts without ros2cli."""
