"""underact_core: the arm model, control laws, switching logic and analysis, free of ROS."""
