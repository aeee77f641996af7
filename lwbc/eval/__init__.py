"""Evaluation: suite files, the episode loop, the paper experiments, metrics, bootstrap statistics, the result
folder and rollout recordings."""
