"""Foot locking: a stance foot's retargeting target holds still on the floor.

Retargeting builds each foot target from the scaled root and scaled limb vectors
(:mod:`lwbc.motion.scaling`). When the human's proportions differ from the robot's (thigh to
shin, hip width), that target drifts while the human's foot stands still: the pelvis moving over
a planted foot moves the scaled chain's end. Within each run of standing frames the foot target
is therefore pinned to the run's median position, with a short smooth blend into and out of the
run so the swing that leads to it and leaves it stays continuous (the correction made at the
run's ends fades out; a target that already stands still is left exactly as it is).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lwbc.motion.procedural import smootherstep


def standing_runs(standing: np.ndarray, min_frames: int = 2) -> list[tuple[int, int]]:
    """(start, stop) index ranges (stop exclusive) of the runs of True at least ``min_frames`` long."""
    edges = np.diff(np.r_[0, standing.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= min_frames]


def lock_stance_feet(xy: np.ndarray, standing: np.ndarray, blend_frames: int = 4) -> np.ndarray:
    """Foot target positions (T, 2) with every standing run held at its median position.

    Outside a run the correction it made at its first (last) frame fades out over
    ``blend_frames`` frames (a quintic ramp), so the result has no jump and a target that already
    stands still is left exactly as it is.
    """
    return pin_runs(xy, standing, blend_frames)


def pin_runs(values: np.ndarray, mask: np.ndarray, blend_frames: int = 4,
             anchor: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Values (T, D) held at ``anchor(values[run])`` (default: the run's median) over every run of
    True in ``mask`` (at least 2 frames), the correction fading out over ``blend_frames`` frames on
    either side (a quintic ramp)."""
    desired = values.copy()
    for a, b in standing_runs(mask):
        desired[a:b] = np.median(values[a:b], axis=0) if anchor is None else np.asarray(anchor(values[a:b]))
    return blend_runs(values, desired, mask, blend_frames)


def blend_runs(values: np.ndarray, desired: np.ndarray, mask: np.ndarray, blend_frames: int = 4,
               min_frames: int = 2) -> np.ndarray:
    """Values (T, D) replaced by ``desired`` over every run of True in ``mask`` (at least
    ``min_frames`` long); the correction made at a run's first (last) frame fades out over
    ``blend_frames`` frames before (after) it, with a quintic ramp, so nothing jumps."""
    out = values.copy()
    num = values.shape[0]
    for a, b in standing_runs(mask, min_frames):
        out[a:b] = desired[a:b]
        before = np.arange(max(a - blend_frames, 0), a)
        after = np.arange(b, min(b + blend_frames, num))
        for k, u, edge in ((before, (before - a + blend_frames + 1) / (blend_frames + 1), a),
                           (after, (b - 1 + blend_frames + 1 - after) / (blend_frames + 1), b - 1)):
            out[k] += smootherstep(u)[:, None] * (desired[edge] - values[edge])
    return out
