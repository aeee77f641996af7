"""Training: the rsl-rl adapter, the PPO teacher, the DAgger student and their training states."""
