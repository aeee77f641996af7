"""The rollout MCAP format: its channels, their JSON schemas and the ``lwbc`` metadata record.

What a rollout file holds, shared by the writer (:class:`lwbc.eval.mcap_log.RolloutWriter`) and
the reader (:func:`lwbc.eval.recording.read_rollout`). One message per channel and control step,
stamped with the simulated time (nanoseconds since the rollout began):

==========================  ===========================  =========================================
topic                       schema (encoding)            content
==========================  ===========================  =========================================
``/robot/geometry``         ``foxglove.SceneUpdate``     the robot's geoms, one entity per body, each
                            (protobuf)                   frame-locked to its ``/tf`` frame; written once
``/tf``                     ``foxglove.FrameTransforms``  every link's pose relative to its parent
``/joints``                 ``foxglove.JointStates``     per joint: angle, velocity, torque (effort)
``/joints/target``          ``foxglove.JointStates``     per joint: the PD target (as ``position``)
``/log``                    ``foxglove.Log``             the active command when it starts, plan
                                                         events, falls and simulator failures
``/reference/geometry``     ``foxglove.SceneUpdate``     the reference robot as a translucent ghost on
                                                         the ``reference/<body>`` frames (written once)
``/reference/tf``           ``foxglove.FrameTransforms``  the reference robot's link poses (when known)
``/reference/markers``      ``foxglove.SceneUpdate``     spheres at the reference keypoints (world)
``/joint_state``            ``lwbc.JointState``          joint names, angles (rad), velocities (rad/s)
``/base_pose``              ``foxglove.PoseInFrame``     pelvis pose in ``world``
``/action``                 ``lwbc.Action``              absolute joint PD targets (rad)
``/command``                ``lwbc.Command``             active text command, its index and time span
``/latent``                 ``lwbc.Latent``              CVAE latent (only when the policy has one)
``/reference/keypoints``    ``lwbc.Keypoints``           reference keypoints, world frame (when tracked)
``/reference/state``        ``lwbc.ReferenceState``      reference robot qpos (when known)
``/status``                 ``lwbc.Status``              fallen / simulator-failure flags, base height
==========================  ===========================  =========================================

``foxglove.*`` protobuf schemas come from ``foxglove-schemas-protobuf`` (:mod:`lwbc.eval.foxglove`);
JSON channels carry JSON schemas. In Foxglove: a 3D panel shows the robot and the ghost (topics
``/robot/geometry``, ``/reference/*``), a plot panel reads e.g. ``/joints.joints[3].effort``, a log
panel ``/log``. The lwbc channels are what :mod:`lwbc.analysis.replay` reads back; version 1
files (no Foxglove scene, joint or log channels) still read.

Metadata records: ``lwbc`` (:func:`make_rollout_metadata`: format version, suite, checkpoint path
and sha256, seed, policy kind, text encoder, package versions), ``robot`` (DoF, joint / body /
keypoint names, control step), any extra records the caller passes (a plan, a suite entry) and,
when the rollout ends normally, ``summary``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

from lwbc.eval.provenance import file_sha256, package_versions

ROLLOUT_FORMAT_VERSION = 2
"""Version of the channel layout and metadata keys above (2 added the Foxglove scene, joint and log channels)."""
READABLE_FORMAT_VERSIONS: tuple[int, ...] = (1, 2)
"""Versions :mod:`lwbc.analysis.replay` reads (version 1 lacks only the Foxglove-only channels)."""
REFERENCE_FRAME_PREFIX = "reference/"
WORLD_FRAME = "world"

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
_VEC3 = {"type": "object", "title": "foxglove.Vector3",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")}}
_NUMBERS = {"type": "array", "items": {"type": "number"}}
_STRINGS = {"type": "array", "items": {"type": "string"}}


def _schema(title: str, description: str, properties: Mapping[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": dict(properties)}


# Foxglove's FrameTransform(s) and PoseInFrame, as its message reference defines their fields.
_FRAME_TRANSFORM = {"type": "object", "title": "foxglove.FrameTransform",
                    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                                   "child_frame_id": {"type": "string"}, "translation": _VEC3,
                                   "rotation": _QUAT}}
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransforms": _schema("foxglove.FrameTransforms", "An array of FrameTransform messages",
                                        {"transforms": {"type": "array", "items": _FRAME_TRANSFORM}}),
    "foxglove.PoseInFrame": _schema("foxglove.PoseInFrame", "A timestamped pose in a named frame",
                                    {"timestamp": _TIME, "frame_id": {"type": "string"},
                                     "pose": {"type": "object", "title": "foxglove.Pose",
                                              "properties": {"position": _VEC3, "orientation": _QUAT}}}),
    "lwbc.JointState": _schema("lwbc.JointState", "Actuated joint angles and velocities, action order",
                               {"timestamp": _TIME, "name": _STRINGS, "position_rad": _NUMBERS,
                                "velocity_rad_per_s": _NUMBERS}),
    "lwbc.Action": _schema("lwbc.Action", "Absolute joint PD targets commanded at this step",
                           {"timestamp": _TIME, "target_rad": _NUMBERS}),
    "lwbc.Command": _schema("lwbc.Command", "The text command active at this step",
                            {"timestamp": _TIME, "text": {"type": "string"}, "index": {"type": "integer"},
                             "start_s": {"type": "number"}, "duration_s": {"type": "number"},
                             "embedding_index": {"type": "integer"}}),
    "lwbc.Latent": _schema("lwbc.Latent", "The policy's latent code at this step (CVAE: mu)",
                           {"timestamp": _TIME, "values": _NUMBERS}),
    "lwbc.Keypoints": _schema("lwbc.Keypoints", "Named 3-D points in a frame",
                              {"timestamp": _TIME, "frame_id": {"type": "string"}, "name": _STRINGS,
                               "positions": {"type": "array", "items": _VEC3}}),
    "lwbc.ReferenceState": _schema("lwbc.ReferenceState", "The reference robot state at this step",
                                   {"timestamp": _TIME, "qpos": _NUMBERS}),
    "lwbc.Status": _schema("lwbc.Status", "Per-step rollout flags",
                           {"timestamp": _TIME, "fallen": {"type": "boolean"},
                            "sim_failed": {"type": "boolean"}, "base_height_m": {"type": "number"}}),
}
TOPICS: dict[str, str] = {
    "/joint_state": "lwbc.JointState", "/base_pose": "foxglove.PoseInFrame", "/action": "lwbc.Action",
    "/command": "lwbc.Command", "/latent": "lwbc.Latent", "/reference/keypoints": "lwbc.Keypoints",
    "/status": "lwbc.Status", "/tf": "foxglove.FrameTransforms", "/reference/tf": "foxglove.FrameTransforms",
    "/reference/state": "lwbc.ReferenceState",
    "/robot/geometry": "foxglove.SceneUpdate", "/reference/geometry": "foxglove.SceneUpdate",
    "/reference/markers": "foxglove.SceneUpdate", "/joints": "foxglove.JointStates",
    "/joints/target": "foxglove.JointStates", "/log": "foxglove.Log",
}
"""Schema of every topic; the ``foxglove.*`` ones in :data:`lwbc.eval.foxglove.PROTOBUF_CLASSES` are protobuf."""


def make_rollout_metadata(*, suite: str, seed: int, checkpoint: str | os.PathLike[str] | None = None,
                          policy_kind: str = "", text_encoder: str = "", randomization: bool = False,
                          **extra: Any) -> dict[str, str]:
    """The ``lwbc`` metadata record: what produced the rollout (all values as strings, MCAP's type)."""
    record = {
        "format_version": str(ROLLOUT_FORMAT_VERSION), "artifact": "rollout", "suite": suite,
        "seed": str(int(seed)), "policy_kind": policy_kind, "text_encoder": text_encoder,
        "randomization": json.dumps(bool(randomization)),
        "checkpoint": "" if checkpoint is None else str(checkpoint),
        "checkpoint_sha256": "" if checkpoint is None else file_sha256(checkpoint),
    }
    record.update({f"{k}_version": v or "not installed" for k, v in package_versions().items()})
    record.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in extra.items()})
    return record


__all__ = ["ROLLOUT_FORMAT_VERSION", "READABLE_FORMAT_VERSIONS", "REFERENCE_FRAME_PREFIX", "WORLD_FRAME",
           "SCHEMAS", "TOPICS", "make_rollout_metadata"]
