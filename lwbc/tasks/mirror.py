"""Left/right mirror maps of the teacher's observations and actions, as (perm, sign) pairs.

``mirrored = x[..., perm] * sign`` for numpy arrays and torch tensors alike. Each block of a
layout gets the rule its physical meaning demands (see ``lwbc.robot.joints``): polar vectors
flip y, axial vectors flip x and z, joint vectors swap sides and negate roll/yaw joints, per-link
quantities swap sides, scalars stay.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lwbc.robot.g1_table import BODIES
from lwbc.robot.joints import (
    AXIAL_SIGN,
    JOINT_NAMES_27,
    KEYPOINT_NAMES,
    LOCKED_FOR_27,
    POLAR_SIGN,
    UPPER_BODY_COMMAND_JOINTS,
    joint_mirror_map,
    name_mirror_perm,
)
from lwbc.sim.layout import (
    NUM_FUTURE_FRAMES,
    PRIVILEGED_LAYOUT,
    PROPRIO_LAYOUT,
    REFERENCE_LAYOUT,
    TEACHER_REFERENCE_LAYOUTS,
    TEACHER_STATE_LAYOUT,
    Layout,
)

# The 28 links of the 27-DoF model: the locked waist links are fused into waist_yaw_link.
LINK_NAMES_27: tuple[str, ...] = tuple(
    b.name for b in BODIES if b.name not in ("waist_roll_link", "torso_link") or not LOCKED_FOR_27
)

MirrorMap = tuple[np.ndarray, np.ndarray]


def _vec3(sign: np.ndarray, count: int = 1, perm_items: np.ndarray | None = None) -> MirrorMap:
    items = np.arange(count) if perm_items is None else perm_items
    perm = (items[:, None] * 3 + np.arange(3)[None, :]).reshape(-1)
    return perm, np.tile(sign, count)


def _joints(names: tuple[str, ...] = JOINT_NAMES_27, signed: bool = True) -> MirrorMap:
    perm, sign = joint_mirror_map(names)
    return perm, (sign if signed else np.ones_like(sign))


def _block_rules() -> dict[str, Callable[[], MirrorMap]]:
    keypoint_perm = name_mirror_perm(KEYPOINT_NAMES)
    future_items = (np.arange(NUM_FUTURE_FRAMES)[:, None] * len(KEYPOINT_NAMES) + keypoint_perm[None, :]).reshape(-1)
    link_perm = name_mirror_perm(LINK_NAMES_27)
    return {
        "base_lin_vel_b": lambda: _vec3(POLAR_SIGN),
        "base_ang_vel_b": lambda: _vec3(AXIAL_SIGN),
        "projected_gravity_b": lambda: _vec3(POLAR_SIGN),
        "keypoint_pos_b": lambda: _vec3(POLAR_SIGN, len(KEYPOINT_NAMES), keypoint_perm),
        "joint_pos": _joints,
        "joint_vel": _joints,
        "last_action": _joints,
        "static_friction": lambda: (np.array([0]), np.ones(1)),
        "dynamic_friction": lambda: (np.array([0]), np.ones(1)),
        "restitution": lambda: (np.array([0]), np.ones(1)),
        "joint_armature": lambda: _joints(signed=False),
        "link_mass": lambda: (link_perm, np.ones(len(link_perm))),
        "external_force_b": lambda: _vec3(POLAR_SIGN),
        "external_torque_b": lambda: _vec3(AXIAL_SIGN),
        "privileged": lambda: layout_mirror(PRIVILEGED_LAYOUT),
        "future_keypoint_pos_b": lambda: _vec3(POLAR_SIGN, len(future_items), future_items),
        "dof_commands": lambda: _joints(UPPER_BODY_COMMAND_JOINTS),
        "ref_joint_pos": _joints,
        "ref_joint_vel": _joints,
        "anchor_pos_b": lambda: _vec3(POLAR_SIGN),
        # R' = M R M with M = diag(1, -1, 1): column x keeps the polar rule, column y gets its negative
        "anchor_rot6d_b": lambda: (np.arange(6), np.concatenate([POLAR_SIGN, -POLAR_SIGN])),
    }


def layout_mirror(layout: Layout) -> MirrorMap:
    """(perm, sign) mirroring a whole vector laid out as ``layout``."""
    rules = _block_rules()
    perms, signs, start = [], [], 0
    for name, n in layout:
        perm, sign = rules[name]()
        if len(perm) != n:
            raise AssertionError(f"mirror rule for {name} has {len(perm)} dims, layout says {n}")
        perms.append(perm + start)
        signs.append(sign)
        start += n
    return np.concatenate(perms), np.concatenate(signs).astype(np.float64)


TEACHER_OBS_LAYOUT: Layout = TEACHER_STATE_LAYOUT + REFERENCE_LAYOUT
"""The teacher actor's input: robot state s_t (175) followed by the reference s_ref (141)."""


def teacher_obs_mirror(observation: str = "paper") -> MirrorMap:
    """Mirror map of the teacher's observation (``paper``: 316 dims, ``tracker``: 379)."""
    return layout_mirror(TEACHER_STATE_LAYOUT + TEACHER_REFERENCE_LAYOUTS[observation])


def proprio_mirror() -> MirrorMap:
    """Mirror map of the student's 90-dim proprioceptive observation."""
    return layout_mirror(PROPRIO_LAYOUT)


def action_mirror() -> MirrorMap:
    """Mirror map of the 27 joint actions."""
    return _joints()
