"""HumanML3D folders to canonical human motion.

Layout: ``new_joints/<id>.npy`` holds a (T, 22, 3) float array of SMPL-order joint positions
in metres at 20 fps, Y up, the person initially facing +Z with their left along +X;
``texts/<id>.txt`` holds one caption per line as ``caption#tokens#start#end``. A line whose
start and end are both 0 (or NaN) describes the whole clip; a line with a range (seconds)
describes a sub-clip, loaded as a separate motion ``<id>_<k>`` (k counting the range lines of
that file from 0) cut to ``[int(start*fps), int(end*fps))`` frames. The whole clip is loaded
only when at least one line describes it, as in HumanML3D's own data loaders.

Axes are converted by the cyclic permutation (x, y, z) -> (z, x, y), which keeps handedness and
turns HumanML3D's initial facing (+Z, left +X, up +Y) into the canonical one (+x, left +y,
up +z); HumanML3D has already put the first frame's pelvis over the origin and the floor at 0.

Difficulty is not part of HumanML3D: it comes from an optional JSON mapping ``{id: "easy" |
"hard"}`` (a sub-clip falls back to its clip's entry), otherwise it is inferred from speed by
:func:`lwbc.motion.sources.infer_difficulty` (hard when the mean horizontal pelvis speed exceeds
1.2 m/s or the pelvis height varies by more than 0.25 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.skeleton import HumanMotion
from lwbc.motion.sources import (
    FailureCollector, LoadResult, check_difficulty, infer_difficulty, read_json_file, y_up_to_z_up,
)

HUMANML3D_FPS = 20.0
"""Frame rate of HumanML3D's ``new_joints`` arrays."""


@dataclass(frozen=True)
class CaptionLine:
    """One line of a HumanML3D caption file."""

    caption: str
    start_s: float
    end_s: float
    line: int

    @property
    def whole_clip(self) -> bool:
        """True when the line describes the whole clip (start and end both 0)."""
        return self.start_s == 0.0 and self.end_s == 0.0


def _seconds(text: str, what: str, where: str) -> float:
    try:
        value = float(text) if text.strip() else 0.0
    except ValueError:
        raise LwbcError(f"{where}: {what} time must be a number of seconds, got {text!r}") from None
    # HumanML3D writes NaN where an annotator gave no range; it means the whole clip.
    return 0.0 if math.isnan(value) else value


def read_caption_file(path: str | Path) -> tuple[CaptionLine, ...]:
    """Parse ``caption#tokens#start#end`` lines; blank lines are skipped, bad ones raise."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise LwbcError(f"{path}: cannot read captions ({error})") from None
    out = []
    for number, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        where = f"{path}:{number}"
        fields = raw.split("#")
        if len(fields) != 4:
            raise LwbcError(f"{where}: expected 'caption#tokens#start#end' (4 fields), got {len(fields)}")
        caption = fields[0].strip()
        if not caption:
            raise LwbcError(f"{where}: empty caption")
        start_s = _seconds(fields[2], "start", where)
        end_s = _seconds(fields[3], "end", where)
        line = CaptionLine(caption=caption, start_s=start_s, end_s=end_s, line=number)
        if not line.whole_clip and not 0.0 <= start_s < end_s:
            raise LwbcError(f"{where}: range {start_s}-{end_s} s must satisfy 0 <= start < end "
                            "(or 0 and 0 for the whole clip)")
        out.append(line)
    if not out:
        raise LwbcError(f"{path}: no captions")
    return tuple(out)


def read_difficulty_map(path: str | Path) -> dict[str, str]:
    """Read a JSON object mapping clip ids to 'easy' or 'hard'."""
    path = Path(path)
    data = read_json_file(path)
    if not isinstance(data, dict):
        raise LwbcError(f"{path}: a difficulty map must be a JSON object {{clip id: easy|hard}}, "
                        f"got {type(data).__name__}")
    return {str(k): check_difficulty(v, f"{path}: clip {k!r}") for k, v in data.items()}


def _read_joints(path: Path) -> np.ndarray:
    try:
        joints = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise LwbcError(f"{path}: cannot read as a .npy array ({error})") from None
    if joints.ndim != 3 or joints.shape[1:] != (22, 3) or joints.shape[0] < 2:
        raise LwbcError(f"{path}: joints have shape {joints.shape}, expected (T, 22, 3) with T >= 2")
    if not np.issubdtype(joints.dtype, np.number):
        raise LwbcError(f"{path}: joints have dtype {joints.dtype}, expected a float array")
    joints = joints.astype(np.float64)
    if not np.all(np.isfinite(joints)):
        frame = int(np.argmax(~np.isfinite(joints).all(axis=(1, 2))))
        raise LwbcError(f"{path}: joints contain NaN or infinite values (first at frame {frame})")
    return y_up_to_z_up(joints)


def _make_motion(name: str, joints_w: np.ndarray, captions: tuple[str, ...], fps: float,
                 difficulties: dict[str, str], parent: str, source: dict) -> HumanMotion:
    known = difficulties.get(name, difficulties.get(parent))
    difficulty = known or infer_difficulty(joints_w, fps)
    return HumanMotion(name=name, joints_w=joints_w, fps=fps, captions=captions, difficulty=difficulty,
                       source={**source, "difficulty_from": "map" if known else "inferred"})


def _load_clip(clip_id: str, npy: Path, txt: Path, fps: float, difficulties: dict[str, str],
               collector: FailureCollector) -> list[HumanMotion]:
    lines = read_caption_file(txt)
    joints_w = _read_joints(npy)
    num_frames = joints_w.shape[0]
    source = {"loader": "humanml3d", "file": str(npy), "captions_file": str(txt)}
    whole = tuple(ln.caption for ln in lines if ln.whole_clip)
    motions = []
    if whole:
        motions.append(_make_motion(clip_id, joints_w, whole, fps, difficulties, clip_id,
                                    {**source, "frame_range": [0, num_frames]}))
    for k, ln in enumerate(ln for ln in lines if not ln.whole_clip):
        start, end = int(ln.start_s * fps), min(int(ln.end_s * fps), num_frames)
        if end - start < 2:
            # One bad range must not cost the clip's other captions.
            collector.failures.append((f"{txt}:{ln.line}", (
                f"{txt}:{ln.line}: range {ln.start_s}-{ln.end_s} s leaves {max(end - start, 0)} frame(s) of the "
                f"{num_frames}-frame clip at {fps:g} fps; needs at least 2")))
            continue
        motions.append(_make_motion(f"{clip_id}_{k}", joints_w[start:end], (ln.caption,), fps, difficulties,
                                    clip_id, {**source, "frame_range": [start, end], "caption_line": ln.line}))
    return motions


def load_humanml3d(folder: str | Path, *, difficulty_map: str | Path | None = None,
                   fps: float = HUMANML3D_FPS) -> LoadResult:
    """Load every clip of a HumanML3D folder; a bad clip becomes a failure entry.

    Raises only when the folder itself is unusable (missing, or holding no motions or captions)
    or the difficulty map is invalid.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LwbcError(f"{folder}: not a HumanML3D folder (expected new_joints/ and texts/ inside)")
    if not fps > 0:
        raise LwbcError(f"{folder}: fps must be positive, got {fps}")
    difficulties = read_difficulty_map(difficulty_map) if difficulty_map is not None else {}
    motions = {p.stem: p for p in sorted((folder / "new_joints").glob("*.npy"))}
    texts = {p.stem: p for p in sorted((folder / "texts").glob("*.txt"))}
    if not motions and not texts:
        raise LwbcError(f"{folder}: empty HumanML3D folder; expected new_joints/<id>.npy and texts/<id>.txt")
    collector = FailureCollector()
    for clip_id in sorted(set(motions) | set(texts)):
        npy, txt = motions.get(clip_id), texts.get(clip_id)
        if npy is None:
            collector.failures.append((str(txt), f"{txt}: caption file without its motion "
                                                 f"new_joints/{clip_id}.npy"))
        elif txt is None:
            collector.failures.append((str(npy), f"{npy}: motion without its caption file texts/{clip_id}.txt"))
        else:
            collector.attempt(npy, lambda i=clip_id, n=npy, t=txt: _load_clip(i, n, t, fps, difficulties,
                                                                              collector))
    return collector.result()
