"""Read recorded rollouts (MCAP) back, summarise them and re-render them offscreen with MuJoCo.

Rendering sets every logged ``qpos`` on the G1 model, runs ``mj_forward`` (which also places
the model's ``track`` camera) and renders with ``mujoco.Renderer``; frames go to an MP4 file
(imageio-ffmpeg) or to numbered PNGs in a folder. MuJoCo picks its OpenGL backend when it is
first imported, so importing this module before MuJoCo sets ``MUJOCO_GL`` to a headless
backend (EGL when libEGL is found, else OSMesa) unless the user has set it.

A file cut short (a run killed mid-write) is read up to its last complete control step, with
a warning; chunks are flushed every simulated second, so at most about a second is lost.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

GL_BACKENDS: tuple[str, ...] = ("egl", "osmesa")
GL_INSTALL_HINT = ("install an offscreen OpenGL backend: EGL (apt-get install libegl1 libgl1 "
                   "libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6, then MUJOCO_GL=osmesa)")


def default_gl_backend() -> str:
    """The headless backend to try first: egl when libEGL is installed, else osmesa when libOSMesa is."""
    if ctypes.util.find_library("EGL"):
        return "egl"
    return "osmesa" if ctypes.util.find_library("OSMesa") else "egl"


if "mujoco" not in sys.modules and not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = default_gl_backend()

import json  # noqa: E402  (after the backend choice: these may import mujoco)
import struct  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mcap.exceptions import InvalidMagic, McapError  # noqa: E402
from mcap.records import Channel, DataEnd, Footer, Message, Metadata  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402

from lwbc.errors import LwbcError  # noqa: E402

try:
    from zstandard import ZstdError  # a zstd chunk cut in the middle
except ImportError:  # zstd not installed: such chunks cannot exist in files written here
    class ZstdError(Exception):  # type: ignore[no-redef]
        """Stand-in so the reader's error handling stays the same without zstandard."""
from lwbc.eval.mcap_log import READABLE_FORMAT_VERSIONS, ROLLOUT_FORMAT_VERSION  # noqa: E402
from lwbc.eval.rollout import summarize_steps  # noqa: E402
from lwbc.robot.g1 import build_g1_model, make_g1_cfg  # noqa: E402
from lwbc.robot.joints import KEYPOINT_NAMES  # noqa: E402

STEP_TOPICS: tuple[str, ...] = ("/joint_state", "/base_pose", "/action", "/command", "/status")
"""Channels every recorded control step has; a step missing any of them is incomplete."""
VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".mkv", ".mov", ".avi")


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
    reference_keypoints_pos_w: np.ndarray | None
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
                   reference_keypoints_pos_w=reference, reference_qpos=reference_qpos, fallen=np.array([bool(s["fallen"]) for s in status]),
                   sim_failed=np.array([bool(s["sim_failed"]) for s in status]), complete=complete, warning=warning)


def build_replay_model(rollout: Rollout) -> mujoco.MjModel:
    """The G1 model the rollout was recorded with (checked against the logged joint names)."""
    num_dof = int(rollout.records["robot"]["num_dof"])
    mjcf = rollout.records["lwbc"].get("robot_mjcf", "")
    if mjcf and not Path(mjcf).is_file():
        raise LwbcError(f"{rollout.path}: recorded on the external model {mjcf}, which is not there any more")
    try:
        cfg = make_g1_cfg(num_dof, mjcf=mjcf)
    except LwbcError as err:
        raise LwbcError(f"{rollout.path}: cannot rebuild the robot: {err}") from err
    model = build_g1_model(cfg)
    if list(cfg.actuated_joints) != rollout.joint_names or model.nq != rollout.qpos.shape[1]:
        raise LwbcError(f"{rollout.path}: logged joints ({len(rollout.joint_names)}, qpos width "
                        f"{rollout.qpos.shape[1]}) do not match this lwbc's {num_dof}-DoF G1 (nq {model.nq})")
    return model


def robot_keypoints(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(T, 7, 3) tracked keypoints (world frame) of each qpos, by forward kinematics."""
    data = mujoco.MjData(model)
    sites = [model.site(f"kp_{n}").id for n in KEYPOINT_NAMES]
    out = np.zeros((len(qpos), len(sites), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[i] = data.site_xpos[sites]
    return out


def summarize_rollout(rollout: Rollout) -> dict[str, Any]:
    """Commands, duration, falls and metrics of a recorded rollout (no rendering)."""
    keypoints = None
    if rollout.reference_keypoints_pos_w is not None:
        keypoints = robot_keypoints(build_replay_model(rollout), rollout.qpos)
    summary = summarize_steps(rollout.time_s, rollout.qpos, rollout.targets_rad, rollout.joint_vel,
                              rollout.command_index, rollout.commands, rollout.dt_s, rollout.fallen,
                              rollout.sim_failed, keypoints, rollout.reference_keypoints_pos_w)
    head = rollout.records["lwbc"]
    summary.update({"file": str(rollout.path), "complete": rollout.complete, "warning": rollout.warning,
                    "suite": head.get("suite", ""), "seed": int(head["seed"]) if head.get("seed") else None,
                    "checkpoint_sha256": head.get("checkpoint_sha256", "")})
    return summary


def _frame_steps(rollout: Rollout, fps: float, max_frames: int | None) -> np.ndarray:
    control_hz = 1.0 / rollout.dt_s
    if not (0 < fps <= control_hz + 1e-9):
        raise LwbcError(f"fps must be in (0, {control_hz:g}] (the control rate), got {fps!r}")
    frame_times = np.arange(0.0, len(rollout.time_s) * rollout.dt_s - 1e-9, 1.0 / fps)
    steps = np.minimum(np.round(frame_times / rollout.dt_s).astype(np.int64), len(rollout.time_s) - 1)
    return steps[:max_frames] if max_frames is not None else steps


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # backend import/context errors come in many types (ImportError, RuntimeError, GL errors)
        backend = os.environ.get("MUJOCO_GL", "") or "default (glfw)"
        raise LwbcError(f"offscreen rendering failed with MUJOCO_GL={backend} "
                        f"({type(err).__name__}: {str(err).splitlines()[0][:160] if str(err) else ''}); "
                        f"{GL_INSTALL_HINT}; 'lwbc replay --summary' needs no OpenGL") from err


def _add_reference_markers(scene: mujoco.MjvScene, points_w: np.ndarray) -> None:
    """Green spheres at the reference keypoints (drawn into the scene's spare geom slots)."""
    eye = np.eye(3).ravel()
    for p in points_w:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(mujoco.mjtGeom.mjGEOM_SPHERE), np.array([0.035, 0, 0]),
                            p.astype(np.float64), eye, np.array([0.1, 0.9, 0.2, 0.7], np.float32))
        scene.ngeom += 1


def render_rollout(rollout: Rollout, out: str | os.PathLike[str], width: int = 640, height: int = 480,
                   fps: float | None = None, max_frames: int | None = None, camera: str = "track") -> dict[str, Any]:
    """Render the rollout to ``out``: a video file (``.mp4``, ...) or a folder of PNG frames."""
    import imageio.v2 as imageio

    out = Path(out)
    as_video = out.suffix.lower() in VIDEO_SUFFIXES
    if width < 16 or height < 16 or (as_video and (width % 2 or height % 2)):
        raise LwbcError(f"frame size {width}x{height}: width and height must be >= 16"
                        f"{' and even for video' if as_video else ''}")
    if max_frames is not None and max_frames < 1:
        raise LwbcError(f"max_frames must be >= 1, got {max_frames}")
    if out.suffix and not as_video:
        raise LwbcError(f"{out}: output must be a video file ({', '.join(VIDEO_SUFFIXES)}) or a folder for PNG frames")
    fps = float(fps) if fps is not None else 1.0 / rollout.dt_s
    steps = _frame_steps(rollout, fps, max_frames)
    model = build_replay_model(rollout)
    cameras = [model.camera(i).name for i in range(model.ncam)]
    if camera not in cameras:
        raise LwbcError(f"camera {camera!r} not in the model; valid: {', '.join(cameras)}")
    data = mujoco.MjData(model)
    renderer = _renderer(model, width, height)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not as_video:
        out.mkdir(parents=True, exist_ok=True)
    video = imageio.get_writer(out, fps=fps, codec="libx264", quality=7, macro_block_size=1) if as_video else None
    try:
        for i, step in enumerate(steps):
            data.qpos[:] = rollout.qpos[step]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            if rollout.reference_keypoints_pos_w is not None:
                _add_reference_markers(renderer.scene, rollout.reference_keypoints_pos_w[step])
            frame = renderer.render()
            if video is not None:
                video.append_data(frame)
            else:
                imageio.imwrite(out / f"frame_{i:05d}.png", frame)
    finally:
        if video is not None:
            video.close()
        renderer.close()
    return {"out": str(out), "frames": int(len(steps)), "fps": fps, "width": width, "height": height,
            "duration_s": float(len(steps) / fps), "format": "video" if as_video else "png",
            "gl_backend": os.environ.get("MUJOCO_GL", "")}


__all__ = ["GL_BACKENDS", "GL_INSTALL_HINT", "default_gl_backend", "Rollout", "read_rollout", "build_replay_model",
           "robot_keypoints", "summarize_rollout", "render_rollout"]
