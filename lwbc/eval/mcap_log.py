"""Rollout recording to MCAP: one :class:`RolloutWriter` per recorded world.

The channels, schemas and metadata records a file holds are the format of
:mod:`lwbc.eval.mcap_format`; :mod:`lwbc.eval.recording` reads them back. Every message is
stamped with the *simulated* time, so a file opens in Foxglove with the robot moving at its
real pace.

The head metadata records (``lwbc``, ``robot``, the caller's extra records) are written first
so a file cut short still says what made it. Chunks are compressed (zstd, else lz4, else none)
and flushed every ``flush_every_s`` of simulated time, which bounds what a killed run loses.

Writes are atomic: the rollout goes to a hidden temporary file beside the target
(``.NAME.PID.XXXXXXXX.tmp``) that replaces the target when :meth:`RolloutWriter.close` finishes
it; a rollout that fails or is interrupted (:meth:`RolloutWriter.abort`) removes it, so the path
holds either a complete recording or what it held before. (A process killed outright leaves the
temporary file, readable up to its last flush.)
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np
from mcap.writer import CompressionType, Writer

import lwbc
from lwbc.errors import LwbcError, choices_message
from lwbc.eval import foxglove as fx
from lwbc.eval.mcap_format import REFERENCE_FRAME_PREFIX, SCHEMAS, TOPICS, WORLD_FRAME
from lwbc.math import quat_conj, quat_mul
from lwbc.outputs import atomic_output
from lwbc.robot.joints import KEYPOINT_NAMES

COMPRESSIONS: tuple[str, ...] = ("zstd", "lz4", "none")


@dataclass(frozen=True)
class McapLogCfg:
    """How rollouts are written."""

    compression: str = "zstd"
    """Chunk compression: zstd, lz4 or none."""
    chunk_size_bytes: int = 512 * 1024
    """Uncompressed bytes collected before a chunk is compressed and written."""
    flush_every_s: float = 1.0
    """Simulated seconds between forced chunk flushes (bounds the loss when a run is killed); 0: never."""
    log_tf: bool = True
    """Write every link's pose on ``/tf`` (the bulk of the file; needed to view the robot in Foxglove)."""

    def __post_init__(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise LwbcError(choices_message("MCAP compression", self.compression, COMPRESSIONS))
        if self.chunk_size_bytes < 1024:
            raise LwbcError(f"chunk_size_bytes must be >= 1024, got {self.chunk_size_bytes}")
        if not (self.flush_every_s >= 0 and np.isfinite(self.flush_every_s)):
            raise LwbcError(f"flush_every_s must be >= 0 (0: never), got {self.flush_every_s}")


def make_mcap_log_cfg(compression: str | None = None, **overrides: Any) -> McapLogCfg:
    """Rollout-writer config; ``compression=None`` picks zstd, else lz4, else none (what is installed)."""
    if compression is None:
        compression = "none"
        for name, module in (("zstd", "zstandard"), ("lz4", "lz4")):
            try:
                __import__(module)
            except ImportError:
                continue
            compression = name
            break
    return McapLogCfg(compression=compression, **overrides)


def _stamp(time_s: float) -> dict[str, int]:
    ns = int(round(time_s * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


class LinkPoses:
    """Every link's pose relative to its parent link, from a qpos (forward kinematics)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.body_names = [model.body(i).name for i in range(model.nbody)]
        self.child_ids = np.arange(1, model.nbody)
        self.parent_ids = model.body_parentid[1:].copy()

    def relative(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(translation (B, 3), rotation wxyz (B, 4)) of bodies 1.. in their parents' frames."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        pos, quat = self.data.xpos, self.data.xquat
        p, c = self.parent_ids, self.child_ids
        rot_p = self.data.xmat[p].reshape(-1, 3, 3)
        trans = np.einsum("kji,kj->ki", rot_p, pos[c] - pos[p])
        return trans, quat_mul(quat_conj(quat[p]), quat[c])


class RolloutWriter:
    """Write one world's rollout to an MCAP file, one :meth:`log_step` per control step.

    Use as a context manager (an exception inside aborts), or call :meth:`close`; :meth:`close`
    with a summary adds the ``summary`` metadata record and the MCAP summary section (index,
    statistics). Until then the file is written under :attr:`temporary_path` (see the module
    docstring); :meth:`abort` removes it.
    """

    def __init__(self, path: str | os.PathLike[str], model: mujoco.MjModel, metadata: Mapping[str, str],
                 joint_names: Sequence[str], control_dt_s: float, cfg: McapLogCfg | None = None,
                 extra_records: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        self.cfg = cfg or make_mcap_log_cfg()
        self.path = Path(path)
        if len(joint_names) != model.nq - 7:
            raise LwbcError(f"{len(joint_names)} joint names for a model with {model.nq - 7} joint coordinates")
        if "format_version" not in metadata:
            raise LwbcError("rollout metadata needs 'format_version' (build it with make_rollout_metadata)")
        self.joint_names = list(joint_names)
        self.links = LinkPoses(model)
        self._closed = True  # until the file is open: close() and abort() then do nothing
        # written to a temporary file beside the target, which replaces it only when the rollout
        # ends normally (close); a failed or interrupted one is removed (abort)
        self._atomic = atomic_output(self.path)
        try:
            self.temporary_path = self._atomic.__enter__()
        except OSError as err:
            raise LwbcError(f"{self.path}: cannot write the rollout file ({err.strerror})") from err
        try:
            self._stream: IO[bytes] = open(self.temporary_path, "wb")
        except OSError as err:
            self._atomic.__exit__(type(err), err, err.__traceback__)  # removes the temporary file
            raise LwbcError(f"{self.path}: cannot write the rollout file ({err.strerror})") from err
        self._closed = False
        try:
            self._start(model, metadata, control_dt_s, extra_records)
        except BaseException as err:
            self.abort(err)
            raise

    def _start(self, model: mujoco.MjModel, metadata: Mapping[str, str], control_dt_s: float,
               extra_records: Mapping[str, Mapping[str, Any]] | None) -> None:
        """The MCAP header, the head metadata records and the robot geometry (flushed at once)."""
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                       "none": CompressionType.NONE}[self.cfg.compression]
        self._writer = Writer(self._stream, chunk_size=self.cfg.chunk_size_bytes, compression=compression)
        self._writer.start(profile="", library=f"lwbc {lwbc.__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._sequence = 0
        self._last_flush_s = 0.0
        self._writer.add_metadata("lwbc", {str(k): str(v) for k, v in metadata.items()})
        body_names = self.links.body_names
        robot = {"num_dof": str(len(self.joint_names)), "nq": str(model.nq), "control_dt_s": repr(float(control_dt_s)),
                 "joint_names": json.dumps(self.joint_names), "body_names": json.dumps(body_names),
                 "keypoint_names": json.dumps(list(KEYPOINT_NAMES)), "world_frame": WORLD_FRAME}
        self._writer.add_metadata("robot", robot)
        for name, record in (extra_records or {}).items():
            self.add_record(name, record)
        self._model = model
        self._last_command: int | None = None
        self._was_fallen = False
        self._ghost_written = False
        self._last_time_s = 0.0
        self._write_proto("/robot/geometry", 0, fx.robot_scene(model))
        self._writer.flush()

    def add_record(self, name: str, record: Mapping[str, Any]) -> None:
        """Add a metadata record; non-string values are stored as JSON."""
        self._writer.add_metadata(name, {str(k): v if isinstance(v, str) else json.dumps(v)
                                         for k, v in record.items()})

    def _channel(self, topic: str) -> int:
        if topic not in self._channel_ids:
            schema_name = TOPICS[topic]
            proto = fx.PROTOBUF_CLASSES.get(schema_name)
            if schema_name not in self._schema_ids:
                if proto is not None:
                    self._schema_ids[schema_name] = self._writer.register_schema(
                        schema_name, "protobuf", fx.descriptor_set(proto))
                else:
                    data = json.dumps(SCHEMAS[schema_name]).encode()
                    self._schema_ids[schema_name] = self._writer.register_schema(schema_name, "jsonschema", data)
            self._channel_ids[topic] = self._writer.register_channel(topic, "protobuf" if proto else "json",
                                                                     self._schema_ids[schema_name])
        return self._channel_ids[topic]

    def _write(self, topic: str, time_ns: int, message: Mapping[str, Any]) -> None:
        self._writer.add_message(self._channel(topic), log_time=time_ns, publish_time=time_ns,
                                 data=json.dumps(message, separators=(",", ":")).encode(), sequence=self._sequence)

    def _write_proto(self, topic: str, time_ns: int, message: Any) -> None:
        self._writer.add_message(self._channel(topic), log_time=time_ns, publish_time=time_ns,
                                 data=message.SerializeToString(), sequence=self._sequence)

    def log_event(self, time_s: float, text: str, level: str = "INFO") -> None:
        """A line on the ``/log`` channel (plan events; commands and falls are logged by :meth:`log_step`)."""
        self._write_proto("/log", int(round(time_s * 1e9)), fx.log_message(time_s, text, level))

    def log_step(self, time_s: float, qpos: np.ndarray, qvel: np.ndarray, targets_rad: np.ndarray,
                 command: Mapping[str, Any], latent: np.ndarray | None = None,
                 reference_keypoint_pos_w: np.ndarray | None = None, fallen: bool = False,
                 sim_failed: bool = False, torques_nm: np.ndarray | None = None,
                 reference_qpos: np.ndarray | None = None) -> None:
        """Record one control step: the state at ``time_s`` and what the policy did from it.

        ``command`` holds ``text``, ``index``, ``start_s``, ``duration_s`` and optionally
        ``embedding_index`` (the command whose embedding the policy saw, default ``index``).
        ``torques_nm`` are the joint torques the step applied; ``reference_qpos`` the reference
        robot's state at ``time_s`` (drawn as the ghost).
        """
        if self._closed:
            raise LwbcError(f"{self.path}: rollout writer already closed")
        qpos = np.asarray(qpos, np.float64)
        qvel = np.asarray(qvel, np.float64)
        nj = len(self.joint_names)
        if qpos.shape != (nj + 7,) or qvel.shape != (nj + 6,) or np.shape(targets_rad) != (nj,):
            raise LwbcError(f"log_step: expected qpos ({nj + 7},), qvel ({nj + 6},), targets ({nj},); got "
                            f"{qpos.shape}, {qvel.shape}, {np.shape(targets_rad)}")
        ns = int(round(time_s * 1e9))
        stamp = _stamp(time_s)
        self._write("/joint_state", ns, {"timestamp": stamp, "name": self.joint_names,
                                         "position_rad": qpos[7:].tolist(), "velocity_rad_per_s": qvel[6:].tolist()})
        w, x, y, z = qpos[3:7].tolist()
        self._write("/base_pose", ns, {"timestamp": stamp, "frame_id": WORLD_FRAME, "pose": {
            "position": dict(zip("xyz", qpos[:3].tolist())), "orientation": {"x": x, "y": y, "z": z, "w": w}}})
        self._write("/action", ns, {"timestamp": stamp, "target_rad": np.asarray(targets_rad, np.float64).tolist()})
        cmd = {"timestamp": stamp, "text": str(command["text"]), "index": int(command["index"]),
               "start_s": float(command["start_s"]), "duration_s": float(command["duration_s"]),
               "embedding_index": int(command.get("embedding_index", command["index"]))}
        self._write("/command", ns, cmd)
        if latent is not None:
            self._write("/latent", ns, {"timestamp": stamp, "values": np.asarray(latent, np.float64).ravel().tolist()})
        if reference_keypoint_pos_w is not None:
            ref = np.asarray(reference_keypoint_pos_w, np.float64).reshape(len(KEYPOINT_NAMES), 3)
            self._write("/reference/keypoints", ns, {
                "timestamp": stamp, "frame_id": WORLD_FRAME, "name": list(KEYPOINT_NAMES),
                "positions": [dict(zip("xyz", p)) for p in ref.tolist()]})
        self._write("/status", ns, {"timestamp": stamp, "fallen": bool(fallen), "sim_failed": bool(sim_failed),
                                    "base_height_m": float(qpos[2])})
        if self.cfg.log_tf:
            self._write("/tf", ns, {"transforms": self._transforms(stamp, qpos)})
        self._log_foxglove(time_s, ns, qpos, qvel, np.asarray(targets_rad, np.float64), cmd, torques_nm,
                           reference_keypoint_pos_w, reference_qpos, fallen, sim_failed)
        self._sequence += 1
        if self.cfg.flush_every_s and time_s - self._last_flush_s >= self.cfg.flush_every_s:
            self._writer.flush()
            self._last_flush_s = time_s

    def _log_foxglove(self, time_s: float, ns: int, qpos: np.ndarray, qvel: np.ndarray, targets: np.ndarray,
                      cmd: Mapping[str, Any], torques_nm: np.ndarray | None, ref_keypoint_pos_w: np.ndarray | None,
                      ref_qpos: np.ndarray | None, fallen: bool, sim_failed: bool) -> None:
        """The Foxglove channels of one step: joints, targets, log lines and the reference ghost."""
        names = self.joint_names
        torque = None if torques_nm is None else np.asarray(torques_nm, np.float64)
        self._write_proto("/joints", ns, fx.joint_states(time_s, names, qpos[7:], qvel[6:], torque))
        self._write_proto("/joints/target", ns, fx.joint_states(time_s, names, targets))
        if cmd["index"] != self._last_command:
            end = cmd["start_s"] + cmd["duration_s"]
            self.log_event(time_s, f"command {cmd['index'] + 1}: {cmd['text'] or '(none)'!r} "
                                   f"({cmd['start_s']:.2f}-{end:.2f} s)")
            self._last_command = int(cmd["index"])
        if fallen and not self._was_fallen:
            self.log_event(time_s, f"fall: base height {qpos[2]:.2f} m", "WARNING")
        self._was_fallen = bool(fallen)
        if sim_failed:
            self.log_event(time_s, "simulator failure: the world was reset", "ERROR")
        if ref_keypoint_pos_w is not None:
            self._write_proto("/reference/markers", ns, fx.keypoint_scene(
                np.asarray(ref_keypoint_pos_w, np.float64).reshape(-1, 3), time_s, "reference_keypoints", WORLD_FRAME))
        if ref_qpos is not None:
            ref = np.asarray(ref_qpos, np.float64)
            if not self._ghost_written:
                self._write_proto("/reference/geometry", ns, fx.robot_scene(
                    self._model, time_s, REFERENCE_FRAME_PREFIX, fx.GHOST_RGBA))
                self._ghost_written = True
            stamp = _stamp(time_s)
            self._write("/reference/state", ns, {"timestamp": stamp, "qpos": ref.tolist()})
            self._write("/reference/tf", ns, {"transforms": self._transforms(stamp, ref, REFERENCE_FRAME_PREFIX)})
        self._last_time_s = time_s

    def _transforms(self, stamp: dict[str, int], qpos: np.ndarray, prefix: str = "") -> list[dict[str, Any]]:
        trans, rot = self.links.relative(qpos)
        names = [prefix + n for n in self.links.body_names]
        parents = [WORLD_FRAME if p == 0 else names[p] for p in self.links.parent_ids]
        return [{"timestamp": stamp, "parent_frame_id": parent, "child_frame_id": names[c],
                 "translation": dict(zip("xyz", t)), "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}}
                for parent, c, t, q in zip(parents, self.links.child_ids, trans.tolist(), rot.tolist())]

    def close(self, summary: Mapping[str, Any] | None = None) -> Path:
        """Finish the file (with a ``summary`` metadata record when given) and move it to its path,
        replacing what was there; returns the path. When finishing fails the file is removed."""
        if not self._closed:
            self._closed = True
            try:
                if summary is not None:
                    self.add_record("summary", summary)
                    if self._last_command is not None:
                        reason = summary.get("failure_reason") or ""
                        self.log_event(self._last_time_s, f"episode end{': ' + str(reason) if reason else ''}")
                self._writer.finish()
                self._stream.close()
            except BaseException as err:
                self._stream.close()
                self._atomic.__exit__(type(err), err, err.__traceback__)
                raise
            try:
                self._atomic.__exit__(None, None, None)
            except OSError as err:
                raise LwbcError(f"{self.path}: cannot write the rollout file ({err.strerror})") from err
        return self.path

    def abort(self, error: BaseException | None = None) -> None:
        """Stop recording and remove the unfinished file: the path keeps what it held before."""
        if not self._closed:
            self._closed = True
            self._stream.close()
            error = error or RuntimeError("rollout aborted")
            self._atomic.__exit__(type(error), error, error.__traceback__)

    def __enter__(self) -> RolloutWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: object) -> None:
        if exc is None:
            self.close()
        else:
            self.abort(exc)


__all__ = ["COMPRESSIONS", "McapLogCfg", "make_mcap_log_cfg", "LinkPoses", "RolloutWriter"]
