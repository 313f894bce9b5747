"""gpg_sim_node: the simulator node (steps gpg_core's dynamics, publishes sensors and motion capture, takes cmd_vel)."""
