"""BVH motion capture files (CMU in its three naming flavours) to canonical human motion.

A BVH file is a joint hierarchy (offsets, channels) followed by one line of channel values per
frame. Joint positions come from forward kinematics of that hierarchy, vectorised over frames:
each joint's rotation channels are intrinsic Euler angles in degrees in the order the joint
declares them (``Zrotation Xrotation Yrotation`` -> R = Rz Rx Ry), and position channels
replace the matching components of its offset (the root's offset is zero in practice).

Skeleton flavours (``daz``, ``motionbuilder``, ``cmu``) are recognised by joint names, see
:mod:`lwbc.motion.bvh_names`.

Where a skeleton splits the neck in two, the canonical neck is the upper joint (``Neck1``,
``upperneck``): like SMPL's neck it sits at shoulder height, the lower one at the top of the
thorax. Canonical joints without a BVH counterpart are derived: spine1..3 lie at fixed arc-length
fractions of the spine chain from the pelvis to the neck (close to the SMPL template's
proportions), and each collar sits between the neck, spine3 and the shoulder, where SMPL puts
it (the BVH collar joints are at the sternum, much closer to the midline). The pelvis is the
BVH root: CMU's sits about 10 cm above the hip joints as SMPL's does, the Daz ``hip`` about
3 cm below them.

After forward kinematics the clip is scaled to metres, turned Z up and aligned to the canonical
frame (facing +x, pelvis over the origin, feet on the floor; see :mod:`lwbc.motion.sources`).
Leading capture artefacts (a held pelvis, a pelvis teleport) are dropped; a teleport later in
the clip, or a leg length no human has (a wrong unit scale), is an error.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lwbc.errors import LwbcError
from lwbc.motion.bvh_names import CENTIMETRE_M, CMU_SCALE_M, match_flavour
from lwbc.motion.skeleton import JOINT_INDEX, SMPL_JOINT_NAMES, HumanMotion
from lwbc.motion.sources import (
    FailureCollector, LoadResult, ManifestEntry, align_to_canonical_frame, check_difficulty, check_leg_length,
    check_no_teleports, infer_difficulty, interpolate_polyline, leading_artefact_frames, leading_blend_frames,
    read_manifest, verify_sha256, y_up_to_z_up,
)

SPINE_FRACTIONS = (0.23, 0.48, 0.60)
"""Arc-length fractions of spine1, spine2, spine3 along the pelvis-to-neck chain."""

_CHANNELS = {f"{a}{k}".lower(): f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


@dataclass(frozen=True)
class BvhSkeleton:
    """A BVH hierarchy in file order (parents before children); End Sites are joints too."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    """(J, 3) offsets from the parent, in file units and axes."""
    channels: tuple[tuple[str, ...], ...]
    """Per joint its channel names in declaration order (empty for End Sites)."""

    @property
    def num_channels(self) -> int:
        """Values per motion line."""
        return sum(len(c) for c in self.channels)


@dataclass(frozen=True)
class BvhClip:
    """A parsed BVH file: hierarchy, raw channel values and the header's frame time."""

    path: Path
    skeleton: BvhSkeleton
    frames: np.ndarray
    """(T, C) channel values, one row per motion line."""
    frame_time_s: float
    line_numbers: np.ndarray
    """(T,) 1-based file line of each frame, for error messages."""


class _Header:
    """Token stream over the HIERARCHY section, remembering each token's line number."""

    def __init__(self, path: Path, lines: list[str]) -> None:
        self.path = path
        self.tokens = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0
        self.end_line = len(lines)

    def fail(self, message: str, line: int | None = None) -> LwbcError:
        """An error located at ``line`` (default: the current token's)."""
        if line is None:
            line = self.tokens[self.pos][1] if self.pos < len(self.tokens) else self.end_line
        return LwbcError(f"{self.path}:{line}: {message}")

    def next(self, what: str) -> tuple[str, int]:
        """The next token and its line; ``what`` names the expectation if the header ends."""
        if self.pos >= len(self.tokens):
            raise self.fail(f"header ends early, expected {what} (truncated file?)")
        self.pos += 1
        return self.tokens[self.pos - 1]

    def expect(self, word: str) -> None:
        """Consume ``word`` or raise."""
        tok, line = self.next(repr(word))
        if tok != word:
            raise self.fail(f"expected {word!r}, got {tok!r}", line)

    def number(self, what: str) -> float:
        """Consume a number or raise."""
        tok, line = self.next(what)
        try:
            return float(tok)
        except ValueError:
            raise self.fail(f"{what} must be a number, got {tok!r}", line) from None


def _parse_joint(h: _Header, name: str, parent: int, out: dict[str, list], end_site: bool) -> None:
    index = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    h.expect("{")
    h.expect("OFFSET")
    out["offsets"].append([h.number("OFFSET value") for _ in range(3)])
    channels: list[str] = []
    if not end_site:
        h.expect("CHANNELS")
        count_tok, line = h.next("channel count")
        if not count_tok.isdigit():
            raise h.fail(f"channel count must be an integer, got {count_tok!r}", line)
        for _ in range(int(count_tok)):
            tok, line = h.next("channel name")
            if tok.lower() not in _CHANNELS:
                raise h.fail(f"unknown channel {tok!r} of joint {name!r}; valid: {', '.join(_CHANNELS.values())}",
                             line)
            channels.append(_CHANNELS[tok.lower()])
    out["channels"].append(tuple(channels))
    while True:
        tok, line = h.next("'}', 'JOINT' or 'End Site'")
        if tok == "}":
            return
        if end_site:
            raise h.fail(f"an End Site cannot contain {tok!r}", line)
        if tok == "JOINT":
            child, _ = h.next("joint name")
            _parse_joint(h, child, index, out, end_site=False)
        elif tok == "End":
            h.expect("Site")
            suffix = sum(n.startswith(f"{name}_end") for n in out["names"])
            _parse_joint(h, f"{name}_end{suffix or ''}", index, out, end_site=True)
        else:
            raise h.fail(f"unexpected {tok!r} in joint {name!r}; valid: JOINT, End Site, }}", line)


def _parse_motion(path: Path, lines: list[str], first_line: int,
                  num_channels: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Frames and frame time from the lines after MOTION (``first_line`` is the 1-based number of
    the line after MOTION)."""
    header = [(first_line + i, ln.strip()) for i, ln in enumerate(lines[:2])]
    if len(header) < 2:
        raise LwbcError(f"{path}:{first_line}: MOTION section lacks 'Frames:' and 'Frame Time:' (truncated?)")
    frames_m = re.fullmatch(r"Frames:\s*(\d+)", header[0][1])
    if not frames_m:
        raise LwbcError(f"{path}:{header[0][0]}: expected 'Frames: <count>', got {header[0][1]!r}")
    time_m = re.fullmatch(r"Frame Time:\s*(\S+)", header[1][1])
    try:
        frame_time_s = float(time_m.group(1)) if time_m else float("nan")
    except ValueError:
        frame_time_s = float("nan")
    if not frame_time_s > 0:
        raise LwbcError(f"{path}:{header[1][0]}: expected 'Frame Time: <seconds > 0>', got {header[1][1]!r}")
    declared = int(frames_m.group(1))
    rows = [(first_line + 2 + i, ln.split()) for i, ln in enumerate(lines[2:])]
    rows = [(n, r) for n, r in rows if r]
    for n, row in rows:
        if len(row) != num_channels:
            hint = " (file cut mid-line?)" if n == rows[-1][0] and len(row) < num_channels else ""
            raise LwbcError(f"{path}:{n}: motion line has {len(row)} values, expected {num_channels} "
                            f"(one per channel){hint}")
    if len(rows) != declared:
        raise LwbcError(f"{path}:{rows[-1][0] if rows else header[1][0]}: header declares {declared} frames "
                        f"but the file holds {len(rows)}" + (" (truncated?)" if len(rows) < declared else ""))
    try:
        values = np.array([v for _, row in rows for v in row], dtype=np.float64)
    except ValueError:
        for n, row in rows:
            for v in row:
                try:
                    float(v)
                except ValueError:
                    raise LwbcError(f"{path}:{n}: non-numeric motion value {v!r}") from None
        raise
    frames = values.reshape(len(rows), num_channels)
    bad = ~np.isfinite(frames).all(axis=1)
    if bad.any():
        raise LwbcError(f"{path}:{rows[int(np.argmax(bad))][0]}: motion line holds NaN or infinite values")
    return frames, frame_time_s, np.array([n for n, _ in rows])


def parse_bvh(path: str | Path) -> BvhClip:
    """Parse a BVH file; any defect raises an LwbcError naming the file and line."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as error:
        raise LwbcError(f"{path}: cannot read ({error.strerror or error})") from None
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    if motion_at is None:
        raise LwbcError(f"{path}:{len(lines)}: no MOTION section (not a BVH file, or truncated header)")
    h = _Header(path, lines[:motion_at])
    h.expect("HIERARCHY")
    h.expect("ROOT")
    root, _ = h.next("root joint name")
    parts: dict[str, list] = {"names": [], "parents": [], "offsets": [], "channels": []}
    _parse_joint(h, root, -1, parts, end_site=False)
    if h.pos < len(h.tokens):
        tok, line = h.tokens[h.pos]
        raise h.fail(f"unexpected {tok!r} after the ROOT joint (only one root is supported)", line)
    skeleton = BvhSkeleton(names=tuple(parts["names"]), parents=tuple(parts["parents"]),
                           offsets=np.asarray(parts["offsets"], dtype=np.float64),
                           channels=tuple(parts["channels"]))
    frames, frame_time_s, line_numbers = _parse_motion(path, lines[motion_at + 1:], motion_at + 2,
                                                       skeleton.num_channels)
    return BvhClip(path=path, skeleton=skeleton, frames=frames, frame_time_s=frame_time_s,
                   line_numbers=line_numbers)


def forward_kinematics(skeleton: BvhSkeleton, frames: np.ndarray) -> np.ndarray:
    """World positions (T, J, 3) of every joint, in file units and axes."""
    num_frames = frames.shape[0]
    pos = np.empty((num_frames, len(skeleton.names), 3))
    rot = np.empty((num_frames, len(skeleton.names), 3, 3))
    col = 0
    for j, channels in enumerate(skeleton.channels):
        trans = np.repeat(skeleton.offsets[j][None], num_frames, axis=0)
        axes, rot_cols = "", []
        for k, channel in enumerate(channels):
            if channel.endswith("position"):
                trans[:, "XYZ".index(channel[0])] = frames[:, col + k]
            else:
                axes += channel[0]
                rot_cols.append(col + k)
        col += len(channels)
        local = (Rotation.from_euler(axes, frames[:, rot_cols], degrees=True).as_matrix() if axes
                 else np.broadcast_to(np.eye(3), (num_frames, 3, 3)))
        parent = skeleton.parents[j]
        if parent < 0:
            pos[:, j], rot[:, j] = trans, local
        else:
            pos[:, j] = pos[:, parent] + np.einsum("tij,tj->ti", rot[:, parent], trans)
            rot[:, j] = rot[:, parent] @ local
    return pos


def _canonical_joints(pos: np.ndarray, skeleton: BvhSkeleton, roles: dict[str, int], where: str) -> np.ndarray:
    out = np.empty((pos.shape[0], len(SMPL_JOINT_NAMES), 3))
    for role, j in roles.items():
        out[:, JOINT_INDEX[role]] = pos[:, j]
    chain = [roles["neck"]]
    while chain[-1] != roles["pelvis"]:
        if skeleton.parents[chain[-1]] < 0:
            raise LwbcError(f"{where}: the neck joint {skeleton.names[roles['neck']]!r} does not descend from "
                            f"the pelvis joint {skeleton.names[roles['pelvis']]!r}")
        chain.append(skeleton.parents[chain[-1]])
    spine = interpolate_polyline(pos[:, chain[::-1]], SPINE_FRACTIONS)
    for k, joint in enumerate(("spine1", "spine2", "spine3")):
        out[:, JOINT_INDEX[joint]] = spine[:, k]
    base = 0.25 * out[:, JOINT_INDEX["neck"]] + 0.25 * out[:, JOINT_INDEX["spine3"]]
    for side in ("left", "right"):
        out[:, JOINT_INDEX[f"{side}_collar"]] = base + 0.5 * out[:, JOINT_INDEX[f"{side}_shoulder"]]
    return out


def _fps_from_frame_time(frame_time_s: float) -> float:
    # Headers round the frame time (0.008333 s); snap to the integer rate it stands for.
    fps = 1.0 / frame_time_s
    return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


def load_bvh(path: str | Path, *, fps: float | None = None, scale_m: float | None = None,
             name: str | None = None, captions: tuple[str, ...] | list[str] = (),
             difficulty: str | None = None, tpose_frame: bool | None = None) -> HumanMotion:
    """Load one BVH file as a canonical :class:`HumanMotion`.

    fps: the true frame rate (default: the header's). scale_m: metres per file unit (default:
    the flavour's, 0.01 for Daz-friendly files, 0.056444 for CMU units). tpose_frame: drop frame
    0 (default: the flavour's convention). Leading capture artefacts (held poses, pelvis
    teleports) and a blend-in from the T-pose (:func:`lwbc.motion.sources.leading_blend_frames`)
    are dropped too; a teleport later in the clip is an error. difficulty: easy or hard; None
    infers it from the motion as the HumanML3D loader does
    (:func:`~lwbc.motion.sources.infer_difficulty`).
    """
    path = Path(path)
    where = str(path)
    if fps is not None and not fps > 0:
        raise LwbcError(f"{where}: fps must be positive, got {fps}")
    if scale_m is not None and not scale_m > 0:
        raise LwbcError(f"{where}: scale_m must be positive, got {scale_m}")
    if difficulty is not None:
        check_difficulty(difficulty, where)
    clip = parse_bvh(path)
    flavour, roles = match_flavour(clip.skeleton.names, where)
    scale = flavour.scale_m if scale_m is None else float(scale_m)
    drop_tpose = flavour.tpose_first_frame if tpose_frame is None else tpose_frame
    frames, lines = (clip.frames[1:], clip.line_numbers[1:]) if drop_tpose else (clip.frames, clip.line_numbers)
    if frames.shape[0] < 2:
        raise LwbcError(f"{where}: needs at least 2 motion frames, has {frames.shape[0]}")
    header_fps = _fps_from_frame_time(clip.frame_time_s)
    rate = header_fps if fps is None else float(fps)
    pos = y_up_to_z_up(forward_kinematics(clip.skeleton, frames) * scale)
    joints = _canonical_joints(pos, clip.skeleton, roles, where)
    check_leg_length(joints, f"{where}: at scale_m={scale}", f"set scale_m to the file's unit in metres "
                     f"(CMU units {CMU_SCALE_M}, centimetres {CENTIMETRE_M})")
    skip = leading_artefact_frames(joints[:, 0], rate)
    joints, lines = joints[skip:], lines[skip:]
    blend = leading_blend_frames(joints, rate)
    joints, lines = joints[blend:], lines[blend:]
    check_no_teleports(joints[:, 0], rate, [f"{where}:{n}" for n in lines])
    joints = align_to_canonical_frame(joints, rate, where)
    inferred = difficulty is None
    difficulty = infer_difficulty(joints, rate) if inferred else difficulty
    source = {"loader": "bvh", "file": str(path), "flavour": flavour.name, "scale_m": scale,
              "header_fps": header_fps, "fps": rate, "tpose_dropped": bool(drop_tpose),
              "first_frame": int(drop_tpose) + skip + blend, "blend_in_frames": blend,
              "difficulty_inferred": inferred,
              "num_file_frames": int(clip.frames.shape[0])}
    try:
        return HumanMotion(name=name or path.stem, joints_w=joints, fps=rate,
                           captions=tuple(captions), difficulty=difficulty, source=source)
    except LwbcError as error:
        raise LwbcError(f"{where}: {error}") from None


def load_bvh_folder(folder: str | Path, manifest: str | Path | None = None, *,
                    fps: float | None = None) -> LoadResult:
    """Load a folder of BVH files; one bad file becomes a failure entry, never an exception.

    With a manifest (given, or ``manifest.json`` in the folder) exactly its clips are loaded,
    with their captions, difficulty, ``true_fps`` and sha256 check; otherwise every ``*.bvh``
    under the folder, named by file stem. ``fps`` overrides every clip's frame rate.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LwbcError(f"{folder}: not a folder of BVH files")
    if fps is not None and not fps > 0:
        raise LwbcError(f"{folder}: fps must be positive, got {fps}")
    if manifest is None and (folder / "manifest.json").is_file():
        manifest = folder / "manifest.json"
    collector = FailureCollector()
    if manifest is not None:
        entries = read_manifest(manifest)
        if not entries:
            raise LwbcError(f"{manifest}: the manifest lists no clips")
        for entry in entries:
            def load_entry(entry: ManifestEntry = entry) -> list[HumanMotion]:
                """One manifest clip, with its captions, labels, true rate and provenance."""
                if not entry.file.is_file():
                    raise LwbcError(f"{entry.file}: listed in {manifest} but not found")
                verify_sha256(entry.file, entry.sha256)
                motion = load_bvh(entry.file, fps=fps or entry.true_fps, name=entry.name,
                                  captions=entry.captions, difficulty=entry.difficulty)
                return [dataclasses.replace(motion, source={**motion.source, **entry.provenance,
                                                            "manifest": str(manifest)})]
            collector.attempt(entry.file, load_entry)
    else:
        files = sorted(folder.rglob("*.bvh"))
        if not files:
            raise LwbcError(f"{folder}: no .bvh files (and no manifest.json)")
        for file in files:
            collector.attempt(file, lambda file=file: [load_bvh(file, fps=fps)])
    return collector.result()
