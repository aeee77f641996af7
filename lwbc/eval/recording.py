"""Rollout files (MCAP) read back: the arrays of every complete control step and the metadata records
of a file written by :class:`lwbc.eval.mcap_log.RolloutWriter`, old format versions included.

A file cut short (a run killed mid-write) is read up to its last complete control step, with
a warning; chunks are flushed every simulated second, so at most about a second is lost.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Channel, DataEnd, Footer, Message, Metadata
from mcap.stream_reader import StreamReader

from lwbc.errors import LwbcError
from lwbc.eval.mcap_format import READABLE_FORMAT_VERSIONS, ROLLOUT_FORMAT_VERSION

try:
    from zstandard import ZstdError  # a zstd chunk cut in the middle
except ImportError:  # zstd not installed: such chunks cannot exist in files written here
    class ZstdError(Exception):  # type: ignore[no-redef]
        """Stand-in so the reader's error handling stays the same without zstandard."""

STEP_TOPICS: tuple[str, ...] = ("/joint_state", "/base_pose", "/action", "/command", "/status")
"""Channels every recorded control step has; a step missing any of them is incomplete."""

@dataclass(frozen=True)
class Rollout:
    """A recorded rollout as arrays over its T complete control steps."""

    path: Path
    records: dict[str, dict[str, str]]
    """Metadata records by name (``lwbc``, ``robot``, ``plan``, ``summary`` when complete)."""
    time_s: np.ndarray
    """(T,) simulated time of each step."""
    qpos: np.ndarray
    """(T, 7 + J) base position, base quaternion (wxyz), joint angles."""
    joint_vel: np.ndarray
    """(T, J) joint velocities (rad/s)."""
    targets_rad: np.ndarray
    """(T, J) absolute PD targets commanded at each step."""
    command_index: np.ndarray
    """(T,) index of the active command."""
    commands: list[dict[str, Any]]
    """Commands seen in the file (``text``, ``start_s``, ``duration_s``), by index."""
    latent: np.ndarray | None
    """(T, L) policy latent, or None when not recorded."""
    reference_keypoint_pos_w: np.ndarray | None
    """(T, 7, 3) reference keypoints, or None when the rollout had no reference."""
    reference_qpos: np.ndarray | None
    """(T, nq) reference robot state (the ghost), or None when not recorded (format 1, or no reference pose)."""
    fallen: np.ndarray
    """(T,) fallen flag as logged."""
    sim_failed: np.ndarray
    """(T,) simulator failure during the step."""
    complete: bool
    """The file ends with a valid MCAP footer."""
    warning: str | None
    """Why the file was read only in part, when it was."""

    @property
    def dt_s(self) -> float:
        """Control step."""
        return float(self.records["robot"]["control_dt_s"])

    @property
    def joint_names(self) -> list[str]:
        """Actuated joint names, column order of the joint arrays."""
        return list(json.loads(self.records["robot"]["joint_names"]))


def _decode(message: Message) -> dict[str, Any]:
    return json.loads(message.data)


def _scan(path: Path) -> tuple[dict[str, dict[str, str]], dict[str, dict[int, dict[str, Any]]], bool, str | None]:
    """(metadata records, topic -> log_time -> message, ends with footer, error that stopped reading)."""
    records: dict[str, dict[str, str]] = {}
    by_topic: dict[str, dict[int, dict[str, Any]]] = {}
    topics: dict[int, str] = {}
    footer = data_end = False
    stopped: str | None = None
    with open(path, "rb") as stream:
        try:
            for record in StreamReader(stream, emit_chunks=False).records:
                if isinstance(record, Channel):
                    if record.message_encoding == "json":  # the Foxglove protobuf channels are for viewers
                        topics[record.id] = record.topic
                elif isinstance(record, Message):
                    if record.channel_id in topics:
                        by_topic.setdefault(topics[record.channel_id], {})[record.log_time] = _decode(record)
                elif isinstance(record, Metadata):
                    records[record.name] = dict(record.metadata)
                elif isinstance(record, DataEnd):
                    data_end = True
                elif isinstance(record, Footer):
                    footer = True
        except McapError as err:
            if not records and not by_topic and isinstance(err, InvalidMagic):
                raise LwbcError(f"{path}: not an MCAP file (bad magic bytes)") from err
            stopped = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
        except (struct.error, EOFError, ValueError, RuntimeError, ZstdError) as err:
            # a record cut in the middle (struct), a half-written compressed chunk (zstd/lz4
            # raise ValueError/RuntimeError subclasses) or a message whose JSON was cut
            stopped = f"{type(err).__name__}: {err}"
    if stopped is None and not footer:
        stopped = "no footer" if not data_end else "summary section incomplete"
    return records, by_topic, footer, stopped


def read_rollout(path: str | os.PathLike[str]) -> Rollout:
    """Read a rollout written by :class:`~lwbc.eval.mcap_log.RolloutWriter` (or what is left of one)."""
    path = Path(path)
    if not path.is_file():
        raise LwbcError(f"{path}: rollout file not found")
    records, by_topic, complete, stopped = _scan(path)
    head = records.get("lwbc")
    if head is None or "robot" not in records:
        raise LwbcError(f"{path}: no lwbc rollout metadata (not written by lwbc run / lwbc eval"
                        f"{', or cut before its header' if stopped else ''})")
    if head.get("format_version") not in {str(v) for v in READABLE_FORMAT_VERSIONS}:
        raise LwbcError(f"{path}: rollout format version {head.get('format_version')!r} (written by lwbc "
                        f"{head.get('lwbc_version', '?')}); this lwbc reads versions "
                        f"{', '.join(map(str, READABLE_FORMAT_VERSIONS))} (current {ROLLOUT_FORMAT_VERSION})")
    stamps = sorted(set.intersection(*(set(by_topic.get(t, {})) for t in STEP_TOPICS)))
    if not stamps:
        raise LwbcError(f"{path}: no complete control step recorded"
                        f"{f' (file cut short: {stopped})' if stopped else ''}")
    joint = [by_topic["/joint_state"][t] for t in stamps]
    pose = [by_topic["/base_pose"][t]["pose"] for t in stamps]
    cmd = [by_topic["/command"][t] for t in stamps]
    status = [by_topic["/status"][t] for t in stamps]
    qpos = np.array([[p["position"][k] for k in "xyz"] + [p["orientation"][k] for k in "wxyz"] + j["position_rad"]
                     for p, j in zip(pose, joint)], np.float64)
    commands: dict[int, dict[str, Any]] = {}
    for c in cmd:
        commands.setdefault(int(c["index"]), {k: c[k] for k in ("text", "start_s", "duration_s")})
    if "plan" in records:
        planned = json.loads(records["plan"]["commands"])
        starts = np.concatenate([[0.0], np.cumsum([c["duration_s"] for c in planned])[:-1]])
        commands = {i: {"text": c["text"], "start_s": float(s), "duration_s": c["duration_s"]}
                    for i, (c, s) in enumerate(zip(planned, starts))}
    ref_state = by_topic.get("/reference/state", {})
    reference_qpos = (np.array([ref_state[t]["qpos"] for t in stamps], np.float64)
                      if ref_state and all(t in ref_state for t in stamps) else None)
    latent_msgs = by_topic.get("/latent", {})
    ref_msgs = by_topic.get("/reference/keypoints", {})
    latent = (np.array([latent_msgs[t]["values"] for t in stamps], np.float64)
              if latent_msgs and all(t in latent_msgs for t in stamps) else None)
    reference = (np.array([[[p[k] for k in "xyz"] for p in ref_msgs[t]["positions"]] for t in stamps], np.float64)
                 if ref_msgs and all(t in ref_msgs for t in stamps) else None)
    time_s = np.array(stamps, np.float64) / 1e9
    warning = None
    if stopped is not None and not complete:
        warning = (f"{path}: file ends early ({stopped}); read {len(stamps)} complete control steps, "
                   f"up to t = {time_s[-1]:.2f} s")
    return Rollout(path=path, records=records, time_s=time_s, qpos=qpos,
                   joint_vel=np.array([j["velocity_rad_per_s"] for j in joint], np.float64),
                   targets_rad=np.array([by_topic["/action"][t]["target_rad"] for t in stamps], np.float64),
                   command_index=np.array([int(c["index"]) for c in cmd], np.int64),
                   commands=[commands[i] for i in sorted(commands)], latent=latent,
                   reference_keypoint_pos_w=reference, reference_qpos=reference_qpos, fallen=np.array([bool(s["fallen"]) for s in status]),
                   sim_failed=np.array([bool(s["sim_failed"]) for s in status]), complete=complete, warning=warning)


__all__ = ["STEP_TOPICS", "Rollout", "read_rollout"]
