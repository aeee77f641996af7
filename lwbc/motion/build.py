"""``lwbc motion build`` and ``lwbc motion info``: human motion in, versioned G1 motion library out.

A clip that fails to load or to retarget is reported once, with its name, and skipped; the
library is still written from the others (exit status 0, failures listed on stderr and in the
JSON). Progress is one plain line per clip on stderr (no progress bar, so logs stay readable).
Only when no clip at all survives is nothing written (exit status 2, one error line that does not
repeat the per-clip lines). Every clip is checked for
feasibility (:mod:`lwbc.motion.check`): the report is stored with the clip in the library
header, each infeasible clip is named on stderr, and ``--strict`` leaves infeasible clips out.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError, choices_message
from lwbc.motion.library import MotionClip, MotionLibrary, load_motion_library
from lwbc.motion.retarget import G1Retargeter, RetargetResult
from lwbc.motion.retarget_problem import RetargetCfg, make_retarget_cfg
from lwbc.motion.skeleton import HumanMotion
from lwbc.robot.joints import KEYPOINT_NAMES

log = logging.getLogger(__name__)

SOURCES: tuple[str, ...] = ("builtin", "bvh", "humanml3d")
RETARGET_ERRORS = (LwbcError, ValueError, FloatingPointError, np.linalg.LinAlgError)
"""What a single clip's retargeting may raise without stopping the build (bad data, not bugs)."""


@dataclass(frozen=True)
class Failure:
    """A clip that did not make it into the library."""

    clip: str
    stage: str
    """"load" or "retarget"."""
    error: str

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {"clip": self.clip, "stage": self.stage, "error": self.error}


def load_source(source: str, path: str | None, manifest: str | None = None,
                fps: float | None = None) -> tuple[list[HumanMotion], list[Failure]]:
    """Load human motions from one of :data:`SOURCES`; per-file failures are returned, not raised."""
    if source not in SOURCES:
        raise LwbcError(choices_message("motion source", source, SOURCES))
    if source != "bvh" and (manifest is not None or fps is not None):
        raise LwbcError("--manifest and --fps apply to --source bvh only")
    if source == "builtin":
        if path is not None:
            raise LwbcError(f"--source builtin takes no folder (got {path!r})")
        from lwbc.motion.builtin import builtin_motions

        return list(builtin_motions()), []
    if path is None:
        raise LwbcError(f"--source {source} needs a folder: lwbc motion build --source {source} DIR --out FILE")
    if source == "bvh":
        from lwbc.motion.bvh import load_bvh_folder

        result = load_bvh_folder(path, manifest, fps=fps)
    else:
        from lwbc.motion.humanml3d import load_humanml3d

        result = load_humanml3d(path)
    return list(result.motions), [Failure(str(f), "load", msg) for f, msg in result.failures]


def select_motions(motions: Sequence[HumanMotion], clips: str | None, max_clips: int | None) -> list[HumanMotion]:
    """Keep the comma-separated ``clips`` (in the given order) and at most ``max_clips`` motions."""
    chosen = list(motions)
    if clips:
        by_name = {m.name: m for m in motions}
        wanted = [c.strip() for c in clips.split(",") if c.strip()]
        unknown = [c for c in wanted if c not in by_name]
        if unknown:
            raise LwbcError(choices_message("clip", unknown[0], sorted(by_name)))
        chosen = [by_name[c] for c in wanted]
    if max_clips is not None:
        if max_clips < 1:
            raise LwbcError(f"--max-clips must be at least 1, got {max_clips}")
        chosen = chosen[:max_clips]
    return chosen


def angular_velocity_w(quat_wxyz: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T, 3) of a quaternion trajectory by central differences."""
    rot = Rotation.from_quat(quat_wxyz, scalar_first=True)
    num = len(quat_wxyz)
    ahead, behind = np.minimum(np.arange(num) + 1, num - 1), np.maximum(np.arange(num) - 1, 0)
    steps = (ahead - behind).astype(np.float64)
    return (rot[ahead] * rot[behind].inv()).as_rotvec() * (fps / steps)[:, None]


def clip_from_result(motion: HumanMotion, result: RetargetResult) -> MotionClip:
    """Library clip of a retargeted motion: poses, finite-difference velocities, keypoints."""
    qpos, dt_s = result.qpos, 1.0 / result.fps
    root_pos, quat = qpos[:, :3], qpos[:, 3:7]
    rot_wb = Rotation.from_quat(quat, scalar_first=True).as_matrix()
    keypoint_pos_w = result.keypoint_pos_w
    keypoint_pos_b = np.einsum("tji,tkj->tki", rot_wb, keypoint_pos_w - root_pos[:, None, :])
    source = {**motion.source, "source_fps": motion.fps, "source_frames": motion.num_frames}
    return MotionClip(
        name=motion.name, captions=tuple(motion.captions), difficulty=motion.difficulty, fps=result.fps,
        root_pos_w=root_pos, root_quat_wxyz=quat, root_lin_vel_w=np.gradient(root_pos, dt_s, axis=0),
        root_ang_vel_w=angular_velocity_w(quat, result.fps), joint_pos=qpos[:, 7:],
        joint_vel=np.gradient(qpos[:, 7:], dt_s, axis=0), keypoint_pos_w=keypoint_pos_w, keypoint_pos_b=keypoint_pos_b,
        source=source, stats=result.stats,
    )


def _fold(text: object) -> str:
    """A message on one line (retargeting errors may span several)."""
    return " ".join(str(text).split())


def retarget_motions(motions: Iterable[HumanMotion], retargeter: G1Retargeter,
                     progress: bool = True) -> tuple[list[MotionClip], list[Failure]]:
    """Retarget each motion; a clip whose retargeting fails is recorded and skipped.

    With ``progress`` each clip gets one line in the progress log (stderr) when it is done: its number, name and
    frames, keypoint error and time, or why it was skipped (the only place that reason is printed).
    """
    clips, failures = [], []
    motions = list(motions)
    for number, motion in enumerate(motions, start=1):
        start = time.perf_counter()
        try:
            clip = clip_from_result(motion, retargeter.retarget(motion))
        except RETARGET_ERRORS as error:
            failures.append(Failure(motion.name, "retarget", _fold(error)))
            note = f"skipped (retarget failed): {failures[-1].error}"
        else:
            clips.append(clip)
            note = (f"{clip.num_frames} frames, mean keypoint error "
                    f"{100.0 * clip.stats['mean_keypoint_err_m']:.2f} cm, {time.perf_counter() - start:.1f} s")
        if progress:
            log.info(f"retarget {number}/{len(motions)} {motion.name}: {note}")
    return clips, failures


def _no_motion_error(path: str | None, failures: Sequence[Failure]) -> LwbcError:
    """One line for a source none of whose files loaded: the count and the first reasons."""
    if not failures:
        return LwbcError("the source holds no motions")
    shown = [f.error if f.error.startswith(f.clip) else f"{f.clip}: {f.error}" for f in failures[:3]]
    more = f"; and {len(failures) - 3} more" if len(failures) > 3 else ""
    return LwbcError(f"nothing to build from {path}: no file loaded ({'; '.join(shown)}{more})")


def build_motion_library(motions: Iterable[HumanMotion], cfg: RetargetCfg | None = None,
                         build_config: dict | None = None, progress: bool = True,
                         check: bool = True) -> tuple[MotionLibrary | None, list[Failure]]:
    """Retarget motions into a :class:`MotionLibrary` (None when every clip failed); with
    ``check`` each clip carries its feasibility report (:mod:`lwbc.motion.check`)."""
    cfg = cfg or make_retarget_cfg()
    retargeter = G1Retargeter(cfg)
    clips, failures = retarget_motions(motions, retargeter, progress)
    if not clips:
        return None, failures
    if check:
        from lwbc.motion.check import FeasibilityChecker

        checker = FeasibilityChecker(cfg.num_dof)
        clips = [dataclasses.replace(c, check=checker.check_clip(c)) for c in clips]
    config = {"retarget": asdict(cfg), **(build_config or {})}
    return MotionLibrary(num_dof=cfg.num_dof, joint_names=retargeter.joint_names, keypoint_names=KEYPOINT_NAMES,
                         fps=cfg.fps, clips=tuple(clips), build_config=config), failures


def _frame_weighted(clips: Sequence[MotionClip], key: str) -> float:
    frames = np.array([c.num_frames for c in clips], dtype=np.float64)
    return float(np.sum(frames * [c.stats[key] for c in clips]) / frames.sum())


def build_library_file(source: str, path: str | None, out: str, manifest: str | None = None, num_dof: int = 27,
                       fps: float | None = None, clips: str | None = None, max_clips: int | None = None,
                       strict: bool = False) -> dict:
    """``lwbc motion build``: load, retarget and write a library; every clip is checked for
    feasibility (the report goes into the library header, one warning per infeasible clip to the
    progress log); ``strict`` leaves the infeasible clips out. Returns the build summary."""
    from lwbc import __version__ as lwbc_version
    from lwbc.limits import MAX_FPS, check_limit
    from lwbc.outputs import check_output_file

    if fps is not None:
        check_limit("--fps", fps, MAX_FPS, minimum=1e-3)
    sources = sorted(Path(path).rglob("*")) if path and Path(path).is_dir() else [path, manifest]
    check_output_file(out, "--out", (".npz",), inputs=[*sources, manifest])
    motions, failures = load_source(source, path, manifest, fps)
    failures = [dataclasses.replace(f, error=_fold(f.error)) for f in failures]
    if not motions:  # nothing loaded: the reasons go into the one error line, not also above it
        raise _no_motion_error(path, failures)
    motions = select_motions(motions, clips, max_clips)
    for f in failures:  # once each, before the (long) retargeting starts
        log.warning(f"lwbc: skipped {f.clip} ({f.stage} failed): {f.error}")
    start = time.perf_counter()
    config = {"source": source, "path": path, "manifest": manifest, "fps_override": fps, "strict": strict,
              "lwbc_version": lwbc_version, "load_failures": [f.as_dict() for f in failures]}
    library, retarget_failures = build_motion_library(motions, make_retarget_cfg(num_dof), config)
    failures += retarget_failures
    wall_s = time.perf_counter() - start
    if library is None:  # each clip's reason is already on its progress line
        raise LwbcError(f"no clip could be retargeted ({len(motions)} tried, each reason above); nothing written")
    trimmed = [{"clip": c.name, "blend_in_frames": int(c.source["blend_in_frames"])}
               for c in library.clips if c.source.get("blend_in_frames")]
    for t in trimmed:
        log.warning(f"lwbc: {t['clip']}: trimmed {t['blend_in_frames']} blend-in frames after the T-pose")
    infeasible = [{"clip": c.name, "failed": c.check["failed"]} for c in library.clips if not c.check["feasible"]]
    for bad in infeasible:
        action = "left out" if strict else "kept"
        log.warning(f"lwbc: infeasible {bad['clip']} ({action}): {'; '.join(bad['failed'])}")
    if strict and infeasible:
        kept = tuple(c for c in library.clips if c.check["feasible"])
        if not kept:
            raise LwbcError(f"--strict: none of the {len(library)} clips is feasible (first: "
                            f"{infeasible[0]['clip']}: {'; '.join(infeasible[0]['failed'])})")
        library = dataclasses.replace(library, clips=kept)
    written = library.save(out)
    frames = sum(c.num_frames for c in library.clips)
    summary = {
        "out": str(written), "format_version": library.format_version, "num_dof": library.num_dof,
        "num_clips": len(library), "num_frames": frames, "duration_s": sum(c.duration_s for c in library.clips),
        "mean_keypoint_err_m": _frame_weighted(library.clips, "mean_keypoint_err_m"),
        "max_keypoint_err_m": max(c.stats["max_keypoint_err_m"] for c in library.clips),
        "joint_limit_violations": sum(c.stats["joint_limit_violations"] for c in library.clips),
        "frames_per_s": frames / wall_s, "wall_s": wall_s, "failures": [f.as_dict() for f in failures],
        "num_infeasible": len(infeasible), "infeasible": infeasible, "strict": strict,
        "left_out": [b["clip"] for b in infeasible] if strict else [], "blend_in_trimmed": trimmed,
    }
    return summary


def build_summary_line(summary: dict) -> str:
    """The one line ``lwbc motion build`` prints without ``--json``."""
    return (f"wrote {summary['out']}: {summary['num_clips']} clips, {summary['num_frames']} frames "
            f"({summary['duration_s']:.1f} s), mean keypoint error {summary['mean_keypoint_err_m'] * 100:.2f} cm, "
            f"{len(summary['failures'])} skipped, {summary['num_infeasible']} infeasible"
            + (" (left out)" if summary["strict"] else ""))


def library_table(library: MotionLibrary, caption_chars: int = 60) -> str:
    """One row per clip: name, frames, duration, difficulty, mean keypoint error, verdict, captions."""
    import pandas as pd

    rows = [{"clip": c.name, "frames": c.num_frames, "duration_s": round(c.duration_s, 2),
             "difficulty": c.difficulty,
             "mean_keypoint_err_cm": round(100.0 * c.stats.get("mean_keypoint_err_m", float("nan")), 2),
             "verdict": verdict(c), "captions": " | ".join(c.captions)[:caption_chars]} for c in library.clips]
    return pd.DataFrame(rows, columns=["clip", "frames", "duration_s", "difficulty", "mean_keypoint_err_cm", "verdict",
                                       "captions"]).to_string(index=False)


def verdict(clip: MotionClip) -> str:
    """"feasible", "infeasible", or "unchecked" (a library built before the check existed)."""
    if "feasible" not in clip.check:
        return "unchecked"
    return "feasible" if clip.check["feasible"] else "infeasible"


def library_info(path: str) -> tuple[dict, MotionLibrary]:
    """``lwbc motion info``: the library's header and per-clip facts, and the library."""
    library = load_motion_library(path)
    duration = sum(c.duration_s for c in library.clips)
    return {
        "path": str(Path(path)), "format_version": library.format_version, "num_dof": library.num_dof,
        "fps": library.fps, "num_clips": len(library), "num_frames": sum(c.num_frames for c in library.clips),
        "duration_s": duration,
        "clips": [{"name": c.name, "num_frames": c.num_frames, "duration_s": c.duration_s,
                   "captions": list(c.captions), "difficulty": c.difficulty,
                   "mean_keypoint_err_m": c.stats.get("mean_keypoint_err_m"), "verdict": verdict(c),
                   "failed": c.check.get("failed", [])} for c in library.clips],
    }, library
