"""Relative tracking of the student's DAgger objective (paper, step 4).

The teacher's reference is re-anchored to the student's own displacement. With p the robot root,
p_ref the reference root and d = p - p_ref (horizontal), ``task.ref_offset_w`` is set to
d(t - dt) so that the reference root lies at p(t - dt) + (p_ref(t) - p_ref(t - dt)): the robot's
displacement over dt is compared with the reference displacement, so the student's accumulated
drift early in training does not push the teacher out of its training distribution. Early in an
episode the state at reset stands in for t - dt. With ``every_step`` the window slides every
step; otherwise the anchor is renewed once per window.
"""

from __future__ import annotations

import numpy as np


class RelativeTracker:
    """Per-world windows of d = robot root - reference root (horizontal) for relative tracking."""

    def __init__(self, num_envs: int, window_steps: int, every_step: bool = True) -> None:
        self.window = max(int(window_steps), 1)
        self.every_step = every_step
        # slot k % (window + 1) holds d at k steps after reset; the slot after it holds d(k - window)
        self.ring = np.zeros((num_envs, self.window + 1, 2))
        self.count = np.zeros(num_envs, dtype=np.int64)
        self.offset_xy = np.zeros((num_envs, 2))

    def reset(self, world_ids: np.ndarray, diff_xy: np.ndarray) -> None:
        """Start windows at the (k, 2) current differences (near zero after reference-state init)."""
        ids = np.asarray(world_ids, dtype=np.int64)
        self.ring[ids] = np.asarray(diff_xy)[:, None, :]
        self.count[ids] = 0
        self.offset_xy[ids] = diff_xy

    def update(self, diff_xy: np.ndarray) -> np.ndarray:
        """Record this step's (N, 2) differences; return the (N, 2) reference offset to apply."""
        rows = np.arange(len(self.count))
        slots = self.ring.shape[1]
        self.ring[rows, self.count % slots] = diff_xy
        due = np.ones(len(rows), bool) if self.every_step else (self.count % self.window == 0)
        self.offset_xy[due] = self.ring[rows, (self.count + 1) % slots][due]
        self.count += 1
        return self.offset_xy.copy()
