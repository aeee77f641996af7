"""Training: the motion-tracking task, the rsl-rl adapter, the PPO teacher and the DAgger student."""
