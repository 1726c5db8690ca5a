"""underact_bringup: start the node graph as separate processes, as ros2 launch would."""
