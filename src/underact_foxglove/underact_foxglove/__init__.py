"""Live view of the graph in Foxglove: the foxglove_bridge node and the shipped layout."""
