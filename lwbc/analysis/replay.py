"""Summarise recorded rollouts (read by :mod:`lwbc.eval.recording`) and re-render them offscreen with MuJoCo.

Rendering sets every logged ``qpos`` on the G1 model, runs ``mj_forward`` (which also places
the model's ``track`` camera) and renders with ``mujoco.Renderer``; frames go to an MP4 file
(imageio-ffmpeg) or to numbered PNGs in a folder. MuJoCo picks its OpenGL backend when it is
first imported, so importing this module before MuJoCo sets ``MUJOCO_GL`` to a headless
backend (EGL when libEGL is found, else OSMesa) unless the user has set it.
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

from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lwbc.errors import LwbcError  # noqa: E402
from lwbc.eval.recording import STEP_TOPICS, Rollout, read_rollout  # noqa: E402,F401 (read here too)
from lwbc.eval.rollout import summarize_steps  # noqa: E402
from lwbc.robot.g1 import build_g1_model, make_g1_cfg  # noqa: E402
from lwbc.robot.joints import KEYPOINT_NAMES  # noqa: E402

VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".mkv", ".mov", ".avi")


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
    if rollout.reference_keypoint_pos_w is not None:
        keypoints = robot_keypoints(build_replay_model(rollout), rollout.qpos)
    summary = summarize_steps(rollout.time_s, rollout.qpos, rollout.targets_rad, rollout.joint_vel,
                              rollout.command_index, rollout.commands, rollout.dt_s, rollout.fallen,
                              rollout.sim_failed, keypoints, rollout.reference_keypoint_pos_w)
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
            if rollout.reference_keypoint_pos_w is not None:
                _add_reference_markers(renderer.scene, rollout.reference_keypoint_pos_w[step])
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
