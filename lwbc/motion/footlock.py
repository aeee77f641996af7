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
    out = xy.copy()
    num = xy.shape[0]
    for a, b in standing_runs(standing):
        anchor = np.median(xy[a:b], axis=0)
        out[a:b] = anchor
        before = np.arange(max(a - blend_frames, 0), a)
        after = np.arange(b, min(b + blend_frames, num))
        for k, u, edge in ((before, (before - a + blend_frames + 1) / (blend_frames + 1), a),
                           (after, (b - 1 + blend_frames + 1 - after) / (blend_frames + 1), b - 1)):
            out[k] += smootherstep(u)[:, None] * (anchor - xy[edge])
    return out
