"""Canonical joint order, keypoints and the left/right mirror map of the G1.

Mirroring reflects the robot through its sagittal (x-z) plane, y -> -y. Under that reflection
a hinge about the y axis (pitch) keeps its angle and hinges about x (roll) or z (yaw) change
sign; left and right links swap. Polar vectors (positions, linear velocities, forces, gravity)
map (x, y, z) -> (x, -y, z); axial vectors (angular velocities, torques) map
(x, y, z) -> (-x, y, -z).
"""

from __future__ import annotations

import numpy as np

from lwbc.robot.g1_table import BODIES, JOINTS

JOINT_NAMES_29: tuple[str, ...] = tuple(j.name for j in JOINTS)
"""All 29 hinge joints in canonical order: 12 leg joints, 3 waist joints, 14 arm joints."""

LOCKED_FOR_27: tuple[str, ...] = ("waist_roll_joint", "waist_pitch_joint")
"""Joints that the paper's 27-DoF configuration locks (removed from the kinematic tree)."""

JOINT_NAMES_27: tuple[str, ...] = tuple(n for n in JOINT_NAMES_29 if n not in LOCKED_FOR_27)
"""The paper's 27 actuated joints: 12 leg joints, waist yaw, 14 arm joints."""

LEG_JOINTS: tuple[str, ...] = JOINT_NAMES_29[:12]
HIP_JOINTS: tuple[str, ...] = tuple(n for n in LEG_JOINTS if "hip" in n)
UPPER_BODY_COMMAND_JOINTS: tuple[str, ...] = ("waist_yaw_joint",) + JOINT_NAMES_29[15:]
"""The teacher's 15 "DoF commands": waist yaw and the 14 arm joints."""

BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES)

KEYPOINT_NAMES: tuple[str, ...] = (
    "torso",
    "left_elbow",
    "right_elbow",
    "left_hand",
    "right_hand",
    "left_foot",
    "right_foot",
)
"""The 7 tracked keypoints, in observation order."""

KEYPOINT_SITES: dict[str, tuple[str, tuple[float, float, float]]] = {
    # keypoint -> (body, site position in body frame). Hands sit on the palm and feet under
    # the ankle on the sole, where a human motion's wrist and foot joints correspond best.
    "torso": ("torso_link", (0.0, 0.0, 0.0)),
    "left_elbow": ("left_elbow_link", (0.0, 0.0, 0.0)),
    "right_elbow": ("right_elbow_link", (0.0, 0.0, 0.0)),
    "left_hand": ("left_wrist_yaw_link", (0.08, 0.0, 0.0)),
    "right_hand": ("right_wrist_yaw_link", (0.08, 0.0, 0.0)),
    "left_foot": ("left_ankle_roll_link", (0.04, 0.0, -0.037)),
    "right_foot": ("right_ankle_roll_link", (0.04, 0.0, -0.037)),
}


def mirror_name(name: str) -> str:
    """Return the name of the mirror counterpart (left <-> right); central names map to themselves."""
    if name.startswith("left_"):
        return "right_" + name[len("left_"):]
    if name.startswith("right_"):
        return "left_" + name[len("right_"):]
    return name


def joint_mirror_sign(name: str) -> float:
    """+1 for pitch joints (hinge about y, unchanged by the reflection), -1 for roll and yaw."""
    axis = {j.name: j.axis for j in JOINTS}[name]
    return 1.0 if abs(axis[1]) > 0.5 else -1.0


def joint_mirror_map(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Permutation and sign that mirror a joint vector ordered as ``names``.

    ``mirrored = sign * q[perm]``. Applying it twice is the identity.
    """
    index = {n: i for i, n in enumerate(names)}
    perm = np.array([index[mirror_name(n)] for n in names], dtype=np.int64)
    sign = np.array([joint_mirror_sign(mirror_name(n)) for n in names], dtype=np.float64)
    return perm, sign


def name_mirror_perm(names: tuple[str, ...]) -> np.ndarray:
    """Permutation that swaps left and right entries of any list of names (bodies, keypoints)."""
    index = {n: i for i, n in enumerate(names)}
    return np.array([index[mirror_name(n)] for n in names], dtype=np.int64)


POLAR_SIGN = np.array([1.0, -1.0, 1.0])
"""Mirror sign of a polar vector (position, linear velocity, force, gravity)."""
AXIAL_SIGN = np.array([-1.0, 1.0, -1.0])
"""Mirror sign of an axial vector (angular velocity, torque)."""


def mirror_polar(v: np.ndarray) -> np.ndarray:
    """Mirror polar 3-vectors in the last axis."""
    return v * POLAR_SIGN


def mirror_axial(v: np.ndarray) -> np.ndarray:
    """Mirror axial 3-vectors in the last axis."""
    return v * AXIAL_SIGN


def mirror_quat_wxyz(q: np.ndarray) -> np.ndarray:
    """Mirror orientations (w, x, y, z) in the last axis: the rotation axis is axial."""
    return q * np.array([1.0, -1.0, 1.0, -1.0])
