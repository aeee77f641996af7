"""The versioned on-disk motion library: retargeted G1 clips in one ``.npz`` file.

Layout (numpy only, nothing pickled; ``np.load(..., allow_pickle=False)`` reads it):

- ``header``: a 0-d unicode array holding JSON: ``kind`` ("lwbc_motion_library"),
  ``format_version``, ``robot`` (``num_dof``, ``joint_names``, ``keypoint_names``), ``fps``,
  ``build_config`` (whatever made the file) and ``clips``: per clip ``name``, ``captions``,
  ``difficulty``, ``source`` (provenance), ``stats`` (retargeting errors), ``check`` (the
  feasibility report of :mod:`lwbc.motion.check`, absent in older files), ``start`` and
  ``num_frames`` (its row range in the arrays below).
- Frame arrays, all clips concatenated along axis 0 (float32): ``root_pos_w`` (N, 3),
  ``root_quat_wxyz`` (N, 4), ``root_lin_vel_w`` (N, 3), ``root_ang_vel_w`` (N, 3),
  ``joint_pos`` (N, D), ``joint_vel`` (N, D), ``keypoint_pos_w`` (N, 7, 3) and
  ``keypoint_pos_b`` (N, 7, 3) (keypoints in the base frame: R_base^T (p_w - root_pos_w)).

Format version 1 differs only in two array names (``keypoints_pos_w``, ``keypoints_pos_b``); it
still reads, its arrays mapped to the current names.

This module deliberately imports neither MuJoCo nor the solver, so training and evaluation
can read a library without the building code.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError, choices_message

FORMAT_VERSION = 2
"""Bumped whenever the layout changes (2 renamed the keypoint arrays); loading a version not in
:data:`READABLE_FORMAT_VERSIONS` fails naming it and ours."""
READABLE_FORMAT_VERSIONS: tuple[int, ...] = (1, 2)
"""Versions :func:`load_motion_library` reads."""
LIBRARY_KIND = "lwbc_motion_library"

FRAME_ARRAYS: dict[str, tuple[int | str, ...]] = {
    "root_pos_w": (3,), "root_quat_wxyz": (4,), "root_lin_vel_w": (3,), "root_ang_vel_w": (3,),
    "joint_pos": ("D",), "joint_vel": ("D",), "keypoint_pos_w": ("K", 3), "keypoint_pos_b": ("K", 3),
}
"""Per-frame arrays of a clip and their trailing shapes (D joints, K keypoints)."""
_OLD_ARRAY_NAMES: dict[int, dict[str, str]] = {
    1: {"keypoint_pos_w": "keypoints_pos_w", "keypoint_pos_b": "keypoints_pos_b"},
}
"""Per older format version, the name a frame array was stored under where it differs from today's."""


@dataclass(frozen=True)
class MotionClip:
    """One retargeted clip at the library's frame rate."""

    name: str
    captions: tuple[str, ...]
    difficulty: str
    fps: float
    root_pos_w: np.ndarray
    """(T, 3) base (pelvis) position, world frame, metres."""
    root_quat_wxyz: np.ndarray
    """(T, 4) base orientation, unit quaternion (w, x, y, z)."""
    root_lin_vel_w: np.ndarray
    """(T, 3) base linear velocity, world frame, m/s."""
    root_ang_vel_w: np.ndarray
    """(T, 3) base angular velocity, world frame, rad/s."""
    joint_pos: np.ndarray
    """(T, D) joint angles in the library's joint order, rad."""
    joint_vel: np.ndarray
    """(T, D) joint velocities, rad/s."""
    keypoint_pos_w: np.ndarray
    """(T, 7, 3) tracked keypoints, world frame."""
    keypoint_pos_b: np.ndarray
    """(T, 7, 3) tracked keypoints, base frame."""
    source: dict = field(default_factory=dict)
    """Provenance: loader, file, frame range, ..."""
    stats: dict = field(default_factory=dict)
    """Retargeting error statistics."""
    check: dict = field(default_factory=dict)
    """Feasibility report (:mod:`lwbc.motion.check`) made when the library was built; empty for
    libraries built before it existed."""

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.root_pos_w.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration (s) from the first to the last frame."""
        return (self.num_frames - 1) / self.fps


@dataclass(frozen=True)
class MotionLibrary:
    """A set of retargeted clips plus the robot contract and the config that built them."""

    num_dof: int
    joint_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    fps: float
    clips: tuple[MotionClip, ...]
    build_config: dict = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        if len(self.joint_names) != self.num_dof:
            raise LwbcError(f"motion library: {len(self.joint_names)} joint names for num_dof {self.num_dof}")
        names = [c.name for c in self.clips]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise LwbcError(f"motion library: duplicate clip names: {', '.join(dup)}")
        for clip in self.clips:
            _check_clip(clip, self.num_dof, len(self.keypoint_names))

    @property
    def names(self) -> tuple[str, ...]:
        """Clip names in library order."""
        return tuple(c.name for c in self.clips)

    def __len__(self) -> int:
        return len(self.clips)

    def clip(self, name: str) -> MotionClip:
        """The clip called ``name`` (an unknown name lists the valid ones)."""
        for c in self.clips:
            if c.name == name:
                return c
        raise LwbcError(choices_message("clip", name, self.names))

    def save(self, path: str | Path) -> Path:
        """Write the library to ``path`` (atomically: a partial file never replaces a good one)."""
        return write_motion_library(self, path)

    @classmethod
    def load(cls, path: str | Path) -> MotionLibrary:
        """Read a library written by :meth:`save` (see :func:`load_motion_library`)."""
        return load_motion_library(path)


def _check_clip(clip: MotionClip, num_dof: int, num_keypoints: int) -> None:
    dims = {"D": num_dof, "K": num_keypoints}
    for key, trailing in FRAME_ARRAYS.items():
        expected = (clip.num_frames, *(dims.get(d, d) for d in trailing))
        actual = getattr(clip, key).shape
        if actual != expected:
            raise LwbcError(f"motion library: clip {clip.name!r}: {key} has shape {actual}, expected {expected}")


def write_motion_library(library: MotionLibrary, path: str | Path) -> Path:
    """Write ``library`` as one ``.npz`` file; returns the path written."""
    path = Path(path)
    clips_meta, start = [], 0
    for c in library.clips:
        clips_meta.append({"name": c.name, "captions": list(c.captions), "difficulty": c.difficulty,
                           "source": c.source, "stats": c.stats, "check": c.check, "start": start,
                           "num_frames": c.num_frames})
        start += c.num_frames
    header = {
        "kind": LIBRARY_KIND, "format_version": FORMAT_VERSION,
        "robot": {"num_dof": library.num_dof, "joint_names": list(library.joint_names),
                  "keypoint_names": list(library.keypoint_names)},
        "fps": library.fps, "build_config": library.build_config, "clips": clips_meta,
    }
    arrays = {"header": np.array(json.dumps(header))}
    for key, trailing in FRAME_ARRAYS.items():
        parts = [np.asarray(getattr(c, key), dtype=np.float32) for c in library.clips]
        width = tuple({"D": library.num_dof, "K": len(library.keypoint_names)}.get(d, d) for d in trailing)
        arrays[key] = np.concatenate(parts, axis=0) if parts else np.zeros((0, *width), np.float32)
    from lwbc.outputs import atomic_output

    with atomic_output(path) as tmp, open(tmp, "wb") as handle:  # a failed write leaves no temporary file
        np.savez(handle, **arrays)
    return path


def _read_header(data: np.lib.npyio.NpzFile, path: Path) -> dict:
    if "header" not in data.files:
        raise LwbcError(f"{path}: not an lwbc motion library (no header; arrays: {', '.join(data.files)})")
    try:
        header = json.loads(str(data["header"][()]))
    except (ValueError, TypeError) as error:
        raise LwbcError(f"{path}: not an lwbc motion library (unreadable header: {error})") from None
    if not isinstance(header, dict) or header.get("kind") != LIBRARY_KIND:
        raise LwbcError(f"{path}: not an lwbc motion library (header kind is not {LIBRARY_KIND!r})")
    version = header.get("format_version")
    if version not in READABLE_FORMAT_VERSIONS:
        readable = " or ".join(str(v) for v in READABLE_FORMAT_VERSIONS)
        raise LwbcError(f"{path}: motion library format_version {version} is not supported; this lwbc "
                        f"writes format_version {FORMAT_VERSION} and reads {readable} "
                        "(rebuild it with `lwbc motion build`)")
    return header


def load_motion_library(path: str | Path) -> MotionLibrary:
    """Load a motion library; a missing file, a file of another kind or another format version
    fails with one message naming the file."""
    path = Path(path)
    if not path.is_file():
        raise LwbcError(f"{path}: no such motion library file")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        raise LwbcError(f"{path}: not an lwbc motion library (not a numpy .npz archive)") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise LwbcError(f"{path}: not an lwbc motion library (a single array, not an .npz archive)")
    with data:
        try:
            return _read_library(data, path)
        except LwbcError:
            raise
        except Exception as error:  # numpy's .npy parser raises many kinds on altered bytes (SyntaxError, TokenError, ...)
            # a damaged archive (a truncated or altered member) fails while its arrays are read
            raise LwbcError(f"{path}: motion library is damaged or malformed ({type(error).__name__}: "
                            f"{str(error)[:120]})") from None


def _read_library(data: np.lib.npyio.NpzFile, path: Path) -> MotionLibrary:
    """The library held by an open archive (header checked, arrays finite)."""
    header = _read_header(data, path)
    # older versions stored some arrays under other names: read those, keep today's names
    renamed = _OLD_ARRAY_NAMES.get(int(header["format_version"]), {})
    stored = {k: renamed.get(k, k) for k in FRAME_ARRAYS}
    missing = [name for name in stored.values() if name not in data.files]
    if missing:
        raise LwbcError(f"{path}: motion library is missing arrays: {', '.join(missing)}")
    try:
        arrays = {k: data[name] for k, name in stored.items()}
        for key, array in arrays.items():
            if np.issubdtype(array.dtype, np.floating) and not np.isfinite(array).all():
                bad = int(np.sum(~np.isfinite(array)))
                raise LwbcError(f"{path}: motion library array {stored[key]!r} holds {bad} NaN or infinite values")
        robot = header["robot"]
        clips = tuple(
            MotionClip(name=m["name"], captions=tuple(m["captions"]), difficulty=m["difficulty"],
                       fps=float(header["fps"]), source=m["source"], stats=m["stats"], check=m.get("check", {}),
                       **{k: a[m["start"]:m["start"] + m["num_frames"]] for k, a in arrays.items()})
            for m in header["clips"])
        return MotionLibrary(num_dof=int(robot["num_dof"]), joint_names=tuple(robot["joint_names"]),
                             keypoint_names=tuple(robot["keypoint_names"]), fps=float(header["fps"]),
                             clips=clips, build_config=header.get("build_config", {}),
                             format_version=int(header["format_version"]))
    except (KeyError, TypeError) as error:
        raise LwbcError(f"{path}: motion library header is malformed (missing {error})") from None
