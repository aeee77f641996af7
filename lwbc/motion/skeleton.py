"""The canonical human skeleton and the in-memory human motion type.

Canonical form: the 22 joints of HumanML3D in SMPL order, positions in metres, world frame
Z up, the person initially facing +x with their left along +y (the robot's own convention).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lwbc.errors import LwbcError

SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
"""The 22 canonical joints, index = position in HumanML3D's ``new_joints`` arrays."""

SMPL_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
"""Parent index of each canonical joint (-1 for the root)."""

DIFFICULTIES: tuple[str, ...] = ("easy", "hard")
"""easy: static or slow motions; hard: agile motions (the paper's curriculum levels)."""

JOINT_INDEX = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}


@dataclass(frozen=True)
class HumanMotion:
    """A captioned human motion in the canonical skeleton."""

    name: str
    joints_w: np.ndarray
    """(T, 22, 3) joint positions in metres, Z up, SMPL order."""
    fps: float
    captions: tuple[str, ...]
    difficulty: str
    source: dict = field(default_factory=dict)
    """Provenance (loader, file, frame range, ...), stored into the motion library."""

    def __post_init__(self) -> None:
        j = self.joints_w
        if j.ndim != 3 or j.shape[1:] != (22, 3):
            raise LwbcError(f"motion {self.name!r}: joints must have shape (T, 22, 3), got {j.shape}")
        if j.shape[0] < 2:
            raise LwbcError(f"motion {self.name!r}: needs at least 2 frames, got {j.shape[0]}")
        if not np.all(np.isfinite(j)):
            raise LwbcError(f"motion {self.name!r}: joint positions contain NaN or infinite values")
        if self.fps <= 0:
            raise LwbcError(f"motion {self.name!r}: fps must be positive, got {self.fps}")
        if self.difficulty not in DIFFICULTIES:
            raise LwbcError(f"motion {self.name!r}: difficulty {self.difficulty!r}; valid: easy, hard")

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.joints_w.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration (s) from the first to the last frame."""
        return (self.num_frames - 1) / self.fps


def mirror_human_joints(joints_w: np.ndarray) -> np.ndarray:
    """Mirror a (T, 22, 3) motion through the x-z plane: y -> -y and left/right joints swap."""
    perm = [JOINT_INDEX[n.replace("left_", "R_").replace("right_", "left_").replace("R_", "right_")]
            for n in SMPL_JOINT_NAMES]
    out = joints_w[:, perm].copy()
    out[..., 1] *= -1.0
    return out
