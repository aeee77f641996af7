"""Evaluation: suite files, per-episode metrics, bootstrap statistics, and the suite runner."""
