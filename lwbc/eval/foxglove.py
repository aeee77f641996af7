"""Foxglove's well-known schemas (the ``foxglove-schemas-protobuf`` package) for rollout files.

What this module builds, as protobuf messages with their ``FileDescriptorSet`` schemas (MCAP
schema encoding ``protobuf``), so Foxglove's 3D, plot and log panels read them as they are:

- :func:`robot_scene`: a ``foxglove.SceneUpdate`` with one entity per body, ``frame_id`` = the
  body's ``/tf`` frame and ``frame_locked``, holding the model's geoms as primitives: boxes as
  cubes, spheres and ellipsoids as spheres, cylinders as cylinders and capsules as a cylinder
  with a sphere at each end (Foxglove has no capsule). The visual geoms are used when the model
  has any, else the collision geoms; planes and meshes are left out.
- :func:`keypoint_scene`: spheres at points in the world frame (the reference keypoints).
- :func:`joint_states`: a ``foxglove.JointStates`` (name, position, velocity, effort per joint).
- :func:`log_message`: a ``foxglove.Log`` line (the active command, plan events, falls).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp

PROTOBUF_CLASSES: dict[str, type[Message]] = {c.DESCRIPTOR.full_name: c for c in (SceneUpdate, JointStates, Log)}
"""The protobuf schemas rollouts use, by schema name (for readers)."""
GHOST_RGBA = (0.15, 0.85, 0.3, 0.35)
"""Colour of the reference ghost (translucent green)."""
_PLANE, _MESH = int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_MESH)


def descriptor_set(cls: type[Message]) -> bytes:
    """The serialised ``FileDescriptorSet`` of a message's file and every file it imports (the MCAP schema)."""
    out, seen = FileDescriptorSet(), set()

    def add(fd: Any) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(out.file.add())

    add(cls.DESCRIPTOR.file)
    return out.SerializeToString()


def stamp(time_s: float) -> Timestamp:
    """A protobuf timestamp of simulated seconds."""
    ns = int(round(time_s * 1e9))
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _pose(pos: np.ndarray, quat_wxyz: np.ndarray) -> Pose:
    w, x, y, z = (float(v) for v in quat_wxyz)
    return Pose(position=Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                orientation=Quaternion(x=x, y=y, z=z, w=w))


def _color(rgba: Sequence[float]) -> Color:
    return Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def display_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the geoms drawn: the visual ones (no collisions) when the model has any, else the colliding ones."""
    kinds = model.geom_type
    drawable = (kinds != _PLANE) & (kinds != _MESH) & (model.geom_bodyid > 0)
    visual = drawable & (model.geom_contype == 0) & (model.geom_conaffinity == 0)
    return np.flatnonzero(visual if visual.any() else drawable)


def add_geom(entity: SceneEntity, model: mujoco.MjModel, g: int, rgba: Sequence[float] | None = None) -> None:
    """Append geom ``g`` (pose in its body frame) to an entity as Foxglove primitives."""
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    pos, quat = model.geom_pos[g], model.geom_quat[g]
    color = _color(model.geom_rgba[g] if rgba is None else rgba)
    if kind == int(mujoco.mjtGeom.mjGEOM_BOX):
        entity.cubes.append(CubePrimitive(pose=_pose(pos, quat), size=Vector3(x=2 * size[0], y=2 * size[1],
                                                                              z=2 * size[2]), color=color))
    elif kind in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)):
        radii = size if kind == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID) else np.repeat(size[0], 3)
        entity.spheres.append(SpherePrimitive(pose=_pose(pos, quat), size=Vector3(x=2 * radii[0], y=2 * radii[1],
                                                                                  z=2 * radii[2]), color=color))
    elif kind in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
        r, half = float(size[0]), float(size[1])
        entity.cylinders.append(CylinderPrimitive(pose=_pose(pos, quat), size=Vector3(x=2 * r, y=2 * r, z=2 * half),
                                                  bottom_scale=1.0, top_scale=1.0, color=color))
        if kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat)
            axis = rot.reshape(3, 3)[:, 2]
            for sign in (-1.0, 1.0):
                entity.spheres.append(SpherePrimitive(pose=_pose(pos + sign * half * axis, quat),
                                                      size=Vector3(x=2 * r, y=2 * r, z=2 * r), color=color))


def robot_scene(model: mujoco.MjModel, time_s: float = 0.0, frame_prefix: str = "",
                rgba: Sequence[float] | None = None) -> SceneUpdate:
    """One entity per body with its geoms, attached to the ``/tf`` frame ``<frame_prefix><body name>``."""
    update = SceneUpdate()
    geoms = display_geoms(model)
    for b in range(1, model.nbody):
        mine = geoms[model.geom_bodyid[geoms] == b]
        if not len(mine):
            continue
        name = frame_prefix + model.body(b).name
        entity = SceneEntity(timestamp=stamp(time_s), frame_id=name, id=name, frame_locked=True)
        for g in mine:
            add_geom(entity, model, int(g), rgba)
        update.entities.append(entity)
    return update


def keypoint_scene(points_w: np.ndarray, time_s: float, entity_id: str, frame_id: str,
                   radius_m: float = 0.04, rgba: Sequence[float] = GHOST_RGBA) -> SceneUpdate:
    """Spheres at (K, 3) points in ``frame_id``, as one entity that each message replaces."""
    entity = SceneEntity(timestamp=stamp(time_s), frame_id=frame_id, id=entity_id, frame_locked=False)
    for p in np.asarray(points_w, np.float64):
        entity.spheres.append(SpherePrimitive(pose=_pose(p, np.array([1.0, 0, 0, 0])),
                                              size=Vector3(x=2 * radius_m, y=2 * radius_m, z=2 * radius_m),
                                              color=_color((rgba[0], rgba[1], rgba[2], min(1.0, rgba[3] * 2)))))
    return SceneUpdate(entities=[entity])


def joint_states(time_s: float, names: Sequence[str], position: np.ndarray, velocity: np.ndarray | None = None,
                 effort: np.ndarray | None = None) -> JointStates:
    """Joint positions (rad) and, when given, velocities (rad/s) and efforts (N m), one entry per name."""
    msg = JointStates(timestamp=stamp(time_s))
    for i, name in enumerate(names):
        joint = JointState(name=name, position=float(position[i]))
        if velocity is not None:
            joint.velocity = float(velocity[i])
        if effort is not None:
            joint.effort = float(effort[i])
        msg.joints.append(joint)
    return msg


def log_message(time_s: float, text: str, level: str = "INFO", name: str = "lwbc") -> Log:
    """One ``foxglove.Log`` line."""
    return Log(timestamp=stamp(time_s), level=Log.Level.Value(level), message=text, name=name)


def read_channels(path: str | Path) -> dict[str, dict[str, Any]]:
    """Per topic of an MCAP file: ``schema`` name, ``schema_encoding``, ``message_encoding`` and message count."""
    from mcap.reader import make_reader

    out: dict[str, dict[str, Any]] = {}
    with open(path, "rb") as stream:
        for schema, channel, _ in make_reader(stream).iter_messages():
            entry = out.setdefault(channel.topic, {"schema": schema.name if schema else "",
                                                   "schema_encoding": schema.encoding if schema else "",
                                                   "message_encoding": channel.message_encoding, "messages": 0})
            entry["messages"] += 1
    return out


def read_proto(path: str | Path, topic: str) -> list[tuple[int, Message]]:
    """``(log time ns, decoded message)`` of a protobuf topic, with the class its schema names."""
    from mcap.reader import make_reader

    out = []
    with open(path, "rb") as stream:
        for schema, _, message in make_reader(stream).iter_messages(topics=[topic]):
            cls = PROTOBUF_CLASSES[schema.name]
            out.append((message.log_time, cls.FromString(message.data)))
    return out


__all__ = ["PROTOBUF_CLASSES", "GHOST_RGBA", "descriptor_set", "stamp", "display_geoms", "add_geom", "robot_scene",
           "keypoint_scene", "joint_states", "log_message", "read_channels", "read_proto"]
