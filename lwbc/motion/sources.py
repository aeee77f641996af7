"""Helpers shared by the human-motion loaders: results with per-file failures, the manifest,
difficulty inference and bringing positions into the canonical world frame.

Canonical frame (see :mod:`lwbc.motion.skeleton`): metres, Z up, the person at the first
frame stands over the origin facing +x with their left along +y, and the lowest foot joint
over the opening second touches z = 0 (HumanML3D also puts the lowest point of the clip on
the floor; restricting it to the feet and the opening second keeps a clip that later steps
down or lies down from being lifted).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.motion.skeleton import DIFFICULTIES, JOINT_INDEX, SMPL_PARENTS, HumanMotion

HARD_ROOT_SPEED_M_PER_S = 1.2
"""A clip whose mean horizontal pelvis speed exceeds this is 'hard' (running, fast walking)."""
HARD_PELVIS_RANGE_M = 0.25
"""A clip whose pelvis height varies by more than this is 'hard' (jumps, squats, falls)."""
FLOOR_WINDOW_S = 1.0
"""The floor is the lowest foot joint over this opening stretch of the clip."""
LEG_LENGTH_RANGE_M = (0.4, 1.4)
"""Hip-knee-ankle length a human can have; outside it the unit scale is wrong."""
MAX_PELVIS_SPEED_M_PER_S = 12.0
BLEND_IN_FACTOR = 1.5
"""A leading frame whose bones turn this many times faster than the clip's 95th percentile is a blend-in."""
BLEND_IN_MAX_S = 1.0
"""Longest blend-in trimmed."""
BLEND_IN_MIN_RAD_PER_S = 2.0
"""Floor of the reference rate, so a nearly still clip's small start is not mistaken for a blend-in."""
"""Above a sprinter's peak: a faster pelvis step between two frames is a capture artefact."""

_FOOT_JOINTS = [JOINT_INDEX[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
_MANIFEST_KEYS = ("file", "name", "cmu_trial", "cmu_description", "captions", "difficulty", "true_fps",
                  "header_fps_wrong", "source", "sha256", "bytes")


@dataclass(frozen=True)
class LoadResult:
    """Motions a loader produced, and the files (or clips) it could not load with the reason."""

    motions: tuple[HumanMotion, ...]
    failures: tuple[tuple[str, str], ...] = ()
    """(file, message) per failure; one bad file never stops the others."""

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the loaded motions, in load order."""
        return tuple(m.name for m in self.motions)


@dataclass
class FailureCollector:
    """Gathers motions and per-file failures while a loader walks a folder."""

    motions: list[HumanMotion] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)

    def attempt(self, file: str | Path, load: Callable[[], Iterable[HumanMotion]]) -> None:
        """Run ``load``; keep its motions, or record the LwbcError it raised against ``file``."""
        try:
            self.motions.extend(load())
        except LwbcError as error:
            self.failures.append((str(file), str(error)))

    def result(self) -> LoadResult:
        """Freeze into a :class:`LoadResult`."""
        return LoadResult(motions=tuple(self.motions), failures=tuple(self.failures))


@dataclass(frozen=True)
class ManifestEntry:
    """One clip of a motion manifest (``manifest.json``: a JSON list of objects)."""

    file: Path
    """Absolute path of the clip, resolved against the manifest's folder."""
    name: str
    captions: tuple[str, ...]
    difficulty: str | None
    """easy or hard; None (not given): inferred from the motion (:func:`infer_difficulty`)."""
    true_fps: float | None
    """The real capture rate where the file's header is wrong (or simply the rate)."""
    sha256: str | None
    provenance: dict
    """The entry's remaining descriptive fields (trial id, description, source)."""


def check_difficulty(value: object, where: str) -> str:
    """Return ``value`` if it is a valid difficulty, else raise naming ``where``."""
    if value not in DIFFICULTIES:
        raise LwbcError(f"{where}: {choices_message('difficulty', value, DIFFICULTIES)}")
    return str(value)


def read_json_file(path: Path) -> object:
    """Parse a JSON file; a missing file or a syntax error names the file (and line)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise LwbcError(f"{path}: cannot read ({error.strerror or error})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise LwbcError(f"{path}:{error.lineno}: invalid JSON ({error.msg})") from None


def _entry_field(entry: dict, key: str, kind: type | tuple[type, ...], where: str) -> object:
    value = entry.get(key)
    if value is not None and not isinstance(value, kind):
        raise LwbcError(f"{where}: {key!r} has the wrong type {type(value).__name__}")
    return value


def read_manifest(path: str | Path) -> tuple[ManifestEntry, ...]:
    """Read a motion manifest strictly: a list of objects with at least ``file``.

    Known keys: file, name, cmu_trial, cmu_description, captions (list of str), difficulty
    (easy|hard; absent: inferred from the motion), true_fps (> 0), header_fps_wrong, source, sha256,
    bytes.
    """
    path = Path(path)
    data = read_json_file(path)
    if not isinstance(data, list):
        raise LwbcError(f"{path}: a manifest must be a JSON list of clip objects, got {type(data).__name__}")
    entries = []
    for i, entry in enumerate(data):
        where = f"{path}: entry {i}"
        if not isinstance(entry, dict):
            raise LwbcError(f"{where}: must be an object, got {type(entry).__name__}")
        unknown = sorted(set(entry) - set(_MANIFEST_KEYS))
        if unknown:
            raise LwbcError(f"{where}: unknown key {unknown[0]!r}; valid: {', '.join(_MANIFEST_KEYS)}")
        file = _entry_field(entry, "file", str, where)
        if not file:
            raise LwbcError(f"{where}: missing 'file'")
        captions = _entry_field(entry, "captions", list, where) or []
        if not all(isinstance(c, str) and c.strip() for c in captions):
            raise LwbcError(f"{where}: 'captions' must be a list of non-empty strings")
        fps = _entry_field(entry, "true_fps", (int, float), where)
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise LwbcError(f"{where}: 'true_fps' must be positive, got {fps}")
        name = _entry_field(entry, "name", str, where) or _entry_field(entry, "cmu_trial", str, where)
        entries.append(ManifestEntry(
            file=(path.parent / file).resolve(),
            name=str(name or Path(file).stem),
            captions=tuple(c.strip() for c in captions),
            difficulty=None if entry.get("difficulty") is None else check_difficulty(entry["difficulty"], where),
            true_fps=None if fps is None else float(fps),
            sha256=_entry_field(entry, "sha256", str, where),
            provenance={("origin" if k == "source" else k): entry[k]
                        for k in ("cmu_trial", "cmu_description", "source") if k in entry},
        ))
    return tuple(entries)


def verify_sha256(path: Path, expected: str | None) -> None:
    """Raise if ``path``'s content does not hash to ``expected`` (skipped when None)."""
    if expected is None:
        return
    actual = hashlib.sha256(path.read_bytes()).hexdigest()
    if actual != expected.lower():
        raise LwbcError(f"{path}: sha256 {actual} does not match the manifest's {expected}")


def infer_difficulty(joints_w: np.ndarray, fps: float) -> str:
    """Difficulty by speed: 'hard' when the mean horizontal pelvis speed exceeds 1.2 m/s or the
    pelvis height varies by more than 0.25 m over the clip, else 'easy'.
    """
    pelvis_w = joints_w[:, JOINT_INDEX["pelvis"]]
    step_m = np.linalg.norm(np.diff(pelvis_w[:, :2], axis=0), axis=1)
    mean_speed_m_per_s = float(step_m.mean() * fps) if step_m.size else 0.0
    height_range_m = float(np.ptp(pelvis_w[:, 2]))
    hard = mean_speed_m_per_s > HARD_ROOT_SPEED_M_PER_S or height_range_m > HARD_PELVIS_RANGE_M
    return "hard" if hard else "easy"


def y_up_to_z_up(points: np.ndarray) -> np.ndarray:
    """Cyclic axis permutation (x, y, z) -> (z, x, y): Y-up data to Z-up, handedness kept.

    A Y-up person facing +z with their left along +x ends up facing +x with their left along +y.
    """
    return points[..., [2, 0, 1]]


def align_to_canonical_frame(joints_w: np.ndarray, fps: float, where: str) -> np.ndarray:
    """Rotate about z so the first frame faces +x, put its pelvis over the origin and the feet
    on the floor (lowest foot joint over the opening second at z = 0).

    Facing is estimated from the left-minus-right vectors of the hips and the shoulders at the
    first frame, since a single pair is unreliable when the pelvis or the chest is twisted.
    """
    first = joints_w[0]
    across = (first[JOINT_INDEX["left_hip"]] - first[JOINT_INDEX["right_hip"]]
              + first[JOINT_INDEX["left_shoulder"]] - first[JOINT_INDEX["right_shoulder"]])
    if np.hypot(across[0], across[1]) < 1e-6:
        raise LwbcError(f"{where}: cannot estimate the facing direction (hips and shoulders coincide)")
    yaw_rad = math.pi / 2 - math.atan2(across[1], across[0])
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([first[0, 0], first[0, 1], 0.0])
    out = (joints_w - origin) @ rot.T
    window = max(2, int(round(FLOOR_WINDOW_S * fps)))
    out[..., 2] -= out[:window, _FOOT_JOINTS, 2].min()
    return out


def interpolate_polyline(points: np.ndarray, fractions: Iterable[float]) -> np.ndarray:
    """Points at the given arc-length fractions along a per-frame polyline.

    ``points`` is (T, K, 3); returns (T, len(fractions), 3). Zero-length segments (joints that
    share a position, common in BVH spines) are skipped naturally by the arc-length search.
    """
    seg = np.linalg.norm(np.diff(points, axis=1), axis=2)  # (T, K-1)
    cum = np.concatenate([np.zeros((points.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)
    out = []
    for frac in fractions:
        target = frac * cum[:, -1:]
        idx = np.clip((cum[:, 1:] < target).sum(axis=1), 0, seg.shape[1] - 1)
        rows = np.arange(points.shape[0])
        t = (target[:, 0] - cum[rows, idx]) / np.maximum(seg[rows, idx], 1e-12)
        t = np.clip(t, 0.0, 1.0)[:, None]
        out.append(points[rows, idx] * (1 - t) + points[rows, idx + 1] * t)
    return np.stack(out, axis=1)


def bone_turn_rate(joints_w: np.ndarray, fps: float) -> np.ndarray:
    """(T-1,) fastest bone rotation between consecutive frames (rad/s): the largest angle any
    parent-to-child bone of the canonical skeleton turns through, times the frame rate."""
    bones = [(c, p) for c, p in enumerate(SMPL_PARENTS) if p >= 0]
    vec = np.stack([joints_w[:, c] - joints_w[:, p] for c, p in bones], axis=1)
    vec /= np.maximum(np.linalg.norm(vec, axis=-1, keepdims=True), 1e-12)
    cos = np.clip(np.sum(vec[1:] * vec[:-1], axis=-1), -1.0, 1.0)
    return np.arccos(cos).max(axis=1) * fps


def leading_blend_frames(joints_w: np.ndarray, fps: float, factor: float = BLEND_IN_FACTOR,
                         max_s: float = BLEND_IN_MAX_S) -> int:
    """How many leading frames are a blend-in from a reference pose (Daz-converted CMU clips
    swing from their T-pose into the first captured pose over a few frames): frames whose fastest
    bone turns more than ``factor`` times faster than the 95th percentile of the clip after its
    first half second. At most ``max_s`` seconds go; a clip too short to judge keeps every frame.
    """
    rate = bone_turn_rate(joints_w, fps)
    settle = int(round(0.5 * fps))
    if rate.size <= settle + 2:
        return 0
    limit = factor * max(float(np.percentile(rate[settle:], 95)), BLEND_IN_MIN_RAD_PER_S)
    fast = rate[:min(int(round(max_s * fps)), rate.size - 2)] > limit
    return int(np.argmin(fast)) if not fast.all() else int(fast.size)


def leading_artefact_frames(pelvis_m: np.ndarray, fps: float) -> int:
    """How many leading frames are capture artefacts: a held pelvis (bit-identical positions in
    consecutive frames: a gap the capture filled with one pose, so none of it is a measurement)
    or a frame from which the pelvis jumps faster than a human moves. At most one second goes.
    """
    num_frames = pelvis_m.shape[0]
    k, limit = 0, min(num_frames - 2, int(round(fps)))
    while k < limit:
        if np.array_equal(pelvis_m[k], pelvis_m[k + 1]):
            while k + 1 < num_frames - 1 and np.array_equal(pelvis_m[k], pelvis_m[k + 1]):
                k += 1
            k += 1
        elif np.linalg.norm(pelvis_m[k + 1] - pelvis_m[k]) * fps > MAX_PELVIS_SPEED_M_PER_S:
            k += 1
        else:
            break
    return max(0, min(k, num_frames - 2))


def check_no_teleports(pelvis_m: np.ndarray, fps: float, frame_where: list[str]) -> None:
    """Raise if the pelvis moves faster than a human between two frames (corrupt data or a wrong
    frame rate); ``frame_where[i]`` locates frame i in messages (file:line)."""
    speed = np.linalg.norm(np.diff(pelvis_m, axis=0), axis=1) * fps
    if speed.size and speed.max() > MAX_PELVIS_SPEED_M_PER_S:
        i = int(np.argmax(speed))
        raise LwbcError(f"{frame_where[i + 1]}: the pelvis jumps {speed[i] / fps:.3f} m from the previous frame "
                        f"({speed[i]:.1f} m/s at {fps:g} fps; a human stays under {MAX_PELVIS_SPEED_M_PER_S:g} "
                        "m/s): corrupt capture or wrong frame rate")


def check_leg_length(joints_w: np.ndarray, where: str, remedy: str) -> None:
    """Raise if the longer hip-knee-ankle chain at the first frame is not a human length."""
    first = joints_w[0]
    leg_m = max(np.linalg.norm(first[JOINT_INDEX[f"{s}_hip"]] - first[JOINT_INDEX[f"{s}_knee"]])
                + np.linalg.norm(first[JOINT_INDEX[f"{s}_knee"]] - first[JOINT_INDEX[f"{s}_ankle"]])
                for s in ("left", "right"))
    low, high = LEG_LENGTH_RANGE_M
    if not low <= leg_m <= high:
        raise LwbcError(f"{where}: leg length {leg_m:.3f} m is not human ({low}-{high} m); {remedy}")
