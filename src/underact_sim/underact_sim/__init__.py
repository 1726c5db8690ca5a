"""underact_sim: the plant simulator node."""
