"""underact_control: the two partly stable controller nodes, the supervisor and the reference."""
