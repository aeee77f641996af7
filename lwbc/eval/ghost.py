"""The reference ghost of a text-command rollout: each plan line's reference clip, placed where the robot is.

A text command has no reference to track, but it has a family (``[family]`` prefix, equal
caption or nearest caption: :func:`lwbc.eval.command_fidelity.resolve_family`), and command
fidelity scores the line against that family's reference clips. :class:`CommandGhost` plays,
from the start of every plan line, the clip whose caption resolved the family (else the
family's first clip), moved so that its first frame's pelvis stands at the robot's pelvis
position and heading at that instant (height and tilt stay the clip's); after its last frame it
holds that frame. So a viewer shows next to the robot what the command's reference motion does
from where the robot was when the command began.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lwbc.eval.fidelity import family_of_clip
from lwbc.math import quat_mul, yaw_of_quat, yaw_quat


def reference_clip_index(family: dict[str, Any], clips: list) -> int | None:
    """Index of the clip that stands for a resolved family: its caption's clip, else the family's first clip."""
    caption = family.get("family_caption")
    for i, clip in enumerate(clips):
        if caption is not None and caption in tuple(getattr(clip, "captions", ())):
            return i
    for i, clip in enumerate(clips):
        if family_of_clip(clip.name) == family.get("family"):
            return i
    return None


class CommandGhost:
    """Per control step, the reference robot state (qpos) and keypoints of the active plan line."""

    def __init__(self, families: list[dict[str, Any]], clips: list) -> None:
        from lwbc.tasks.reference import ReferenceMotions

        self.clip_of = [reference_clip_index(f, clips) for f in families]
        self.names = [None if i is None else clips[i].name for i in self.clip_of]
        self.ref = ReferenceMotions(clips) if clips else None
        self.durations = [0.0 if i is None else (len(clips[i].joint_pos) - 1) / float(clips[i].fps)
                          for i in self.clip_of]
        self._anchor: tuple[int, np.ndarray, float] | None = None

    def at(self, command_index: int, local_time_s: float,
           robot_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(qpos (nq,), keypoints (7, 3)) of the ghost, or None when the line has no reference clip."""
        clip = self.clip_of[command_index] if command_index < len(self.clip_of) else None
        if clip is None or self.ref is None:
            return None
        first = self.ref.frame(np.array([clip]), np.array([0.0]))
        if self._anchor is None or self._anchor[0] != command_index:
            shift = float(yaw_of_quat(robot_qpos[3:7])) - float(yaw_of_quat(first.root_quat_wxyz[0]))
            self._anchor = (command_index, np.asarray(robot_qpos[:2], np.float64).copy(), shift)
        _, origin_xy, shift = self._anchor
        now = self.ref.frame(np.array([clip]), np.array([min(local_time_s, self.durations[command_index])]))
        c, s = np.cos(shift), np.sin(shift)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        start = np.array([first.root_pos_w[0, 0], first.root_pos_w[0, 1], 0.0])
        offset = np.array([origin_xy[0], origin_xy[1], 0.0])

        def place(p: np.ndarray) -> np.ndarray:
            return (p - start) @ rot.T + offset

        pos = place(now.root_pos_w[0])
        quat = quat_mul(yaw_quat(shift), now.root_quat_wxyz[0])
        qpos = np.concatenate([pos, quat / np.linalg.norm(quat), now.joint_pos[0]])
        return qpos, place(now.keypoint_pos_w[0])


__all__ = ["reference_clip_index", "CommandGhost"]
