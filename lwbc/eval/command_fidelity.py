"""Command fidelity of text-only rollouts: families resolved, reference signatures, rows and report table.

:mod:`lwbc.eval.fidelity` holds the pure signature and scoring kernels; this module connects them to
motion-library clips, rollouts and result folders:

- **family of a command** (:func:`resolve_family`), in this order: an explicit family (a suite's
  family column, a plan's ``[family]`` annotation); a command that is exactly a caption of a library
  clip (case and surrounding spaces ignored) takes that clip's family; otherwise the family of the
  clip whose caption is nearest to the command in the policy's text-embedding space (cosine
  similarity), which is what the student itself would be closest to. The source and the matched
  caption are reported with the family.
- **reference signatures** (:class:`ReferenceSignatures`): a clip's signature over the same number
  of frames as the rollout span, sampled at the rollout's control rate from the clip's first frame;
  a span longer than the clip holds its last frame (as the evaluation's reference does).
- **rows**: ``command_fidelity`` (score in [0, 1]), ``command_fidelity_pass`` (1 when every applicable
  check passed) and ``fidelity_<check>`` (1 / 0, NaN when not applicable) per episode; NaN when the
  library holds no reference clip of the family.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from lwbc.errors import LwbcError
from lwbc.eval.fidelity import Fidelity, Signature, best_match, compute_signature, family_of_clip, family_spec
from lwbc.eval.stats import bootstrap_mean_ci
from lwbc.robot.joints import KEYPOINT_NAMES

if TYPE_CHECKING:
    from lwbc.eval.drive import Trace

HANDS = [KEYPOINT_NAMES.index("left_hand"), KEYPOINT_NAMES.index("right_hand")]
FEET = [KEYPOINT_NAMES.index("left_foot"), KEYPOINT_NAMES.index("right_foot")]
SCORE_METRICS: tuple[str, ...] = ("command_fidelity", "command_fidelity_pass")
"""Metrics every scored episode gets."""
CHECK_PREFIX = "fidelity_"


def keypoint_signature(pelvis_pos_w: np.ndarray, pelvis_quat_wxyz: np.ndarray, keypoint_pos_w: np.ndarray,
                       dt_s: float, fallen: np.ndarray | None = None) -> Signature:
    """Signature of a span from the pelvis (T, 3), its orientation (T, 4) and the 7 tracked keypoints (T, 7, 3)."""
    keypoint = np.asarray(keypoint_pos_w, np.float64)
    return compute_signature(pelvis_pos_w, pelvis_quat_wxyz, keypoint[:, HANDS], keypoint[:, FEET], dt_s, fallen)


def clip_signature(clip, frames: int, dt_s: float) -> Signature:
    """Signature of a library clip's first ``frames`` frames at spacing ``dt_s`` (its last frame held)."""
    stride = max(1, int(round(dt_s * float(clip.fps))))
    index = np.minimum(np.arange(max(frames, 2)) * stride, clip.num_frames - 1)
    return keypoint_signature(clip.root_pos_w[index], clip.root_quat_wxyz[index], clip.keypoint_pos_w[index],
                              stride / float(clip.fps))


class ReferenceSignatures:
    """Reference signatures of a library's clips, computed once per (clip, frames)."""

    def __init__(self, clips: list) -> None:
        self.clips = {c.name: c for c in clips}
        self._cache: dict[tuple[str, int, float], Signature] = {}

    def signature(self, clip: str, frames: int, dt_s: float) -> Signature:
        """The clip's signature over ``frames`` frames."""
        key = (clip, frames, dt_s)
        if key not in self._cache:
            self._cache[key] = clip_signature(self.clips[clip], frames, dt_s)
        return self._cache[key]

    def score(self, family: str, sig: Signature, frames: int, dt_s: float) -> Fidelity | None:
        """``sig`` against the family's reference clips in the library (None when it holds none)."""
        spec = family_spec(family, tuple(self.clips))
        refs = {c: self.signature(c, frames, dt_s) for c in spec.clips if c in self.clips}
        return best_match(sig, refs, spec.checks) if refs else None


def check_names(family: str, clip_names: tuple[str, ...] | list[str] = ()) -> tuple[str, ...]:
    """The checks of ``family`` (for planning rows)."""
    return family_spec(family, tuple(clip_names)).checks


def metric_names(family: str, clip_names: tuple[str, ...] | list[str] = ()) -> tuple[str, ...]:
    """Every fidelity metric an episode of ``family`` writes."""
    return SCORE_METRICS + tuple(CHECK_PREFIX + c for c in check_names(family, clip_names))


def fidelity_values(fid: Fidelity | None, checks: tuple[str, ...], per_check: bool = True) -> dict[str, float]:
    """Row values of one episode's fidelity (NaN when there was no reference)."""
    if fid is None:
        values = {m: math.nan for m in SCORE_METRICS}
        passes = {c: math.nan for c in checks}
    else:
        values = {"command_fidelity": fid.command_fidelity, "command_fidelity_pass": float(fid.passed)}
        passes = fid.check_passes()
    if per_check:
        values.update({CHECK_PREFIX + c: passes[c] for c in checks})
    return values


def trace_fidelity(trace: Trace, world: int, family: str, references: ReferenceSignatures,
                   steps: slice = slice(None)) -> dict[str, float]:
    """Fidelity row values of one world's rollout (over ``steps``) against ``family``'s reference clips."""
    sl = np.arange(trace.steps)[steps]
    checks = family_spec(family, tuple(references.clips)).checks
    if len(sl) < 2:  # one frame shows no behaviour
        return fidelity_values(None, checks)
    sig = keypoint_signature(trace.base_pos_w[world, sl], trace.base_quat_wxyz[world, sl],
                             trace.keypoint_pos_w[world, sl], trace.dt_s, trace.fallen[world, sl])
    fid = references.score(family, sig, len(sl), trace.dt_s)
    return fidelity_values(fid, checks)


def _normal(text: str) -> str:
    return " ".join(text.lower().split())


def resolve_family(text: str, family: str | None, clips: list,
                   encode: Callable[[list[str]], np.ndarray] | None) -> dict[str, object]:
    """``{family, family_source, family_caption, family_similarity}`` of a command (module docstring)."""
    names = [c.name for c in clips]
    if family:
        family_spec(family, names)  # raises naming the valid families
        return {"family": family, "family_source": "given", "family_caption": None, "family_similarity": None}
    captions = [(cap, c.name) for c in clips for cap in c.captions]
    for cap, clip in captions:
        if _normal(cap) == _normal(text):
            return {"family": family_of_clip(clip), "family_source": "caption", "family_caption": cap,
                    "family_similarity": 1.0}
    if encode is None or not captions:
        raise LwbcError(f"command {text!r}: no family given and no caption to infer it from")
    emb = np.asarray(encode([text] + [cap for cap, _ in captions]), np.float64)
    unit = emb / np.maximum(np.linalg.norm(emb, axis=1, keepdims=True), 1e-12)
    sim = unit[1:] @ unit[0]
    best = int(np.argmax(sim))
    return {"family": family_of_clip(captions[best][1]), "family_source": "nearest_caption",
            "family_caption": captions[best][0], "family_similarity": float(sim[best])}


def _format(values: pd.Series) -> str:
    agg = bootstrap_mean_ci(np.asarray(values, np.float64))
    if not np.isfinite(agg.mean):
        return "n/a"
    return f"{100 * agg.mean:.1f} % [{100 * agg.ci_low:.1f}, {100 * agg.ci_high:.1f}]"


def fidelity_table(rows: pd.DataFrame) -> pd.DataFrame | None:
    """Command fidelity and pass rate per policy, experiment and category (mean [95 % CI]); None without rows."""
    if "experiment" not in rows or rows.empty:
        return None
    mine = rows[rows["metric"].isin(SCORE_METRICS)]
    if mine.empty:
        return None
    table = []
    for (policy, experiment, category), group in mine.groupby(["policy", "experiment", "category"], sort=False,
                                                              dropna=False):
        score = group.loc[group["metric"] == "command_fidelity", "value"]
        passed = group.loc[group["metric"] == "command_fidelity_pass", "value"]
        table.append({"policy": policy, "experiment": experiment,
                      "category": "" if pd.isna(category) else category, "episodes": int(score.notna().sum()),
                      "command fidelity": _format(score), "passed all checks": _format(passed)})
    return pd.DataFrame(table, columns=["policy", "experiment", "category", "episodes", "command fidelity",
                                        "passed all checks"])


FIDELITY_NOTE = ("Command fidelity: what the robot did (travel, heading, hands, pelvis, stepping) against the "
                 "command family's reference clips over the same time (lwbc/eval/fidelity.py), scored by its "
                 "worst check; an episode passes when every check of its family passes (fidelity >= 50 %). "
                 "Mean [95 % bootstrap CI] over episodes.")


def command_fidelity_section(rows: pd.DataFrame, render: Callable[[pd.DataFrame], str]) -> list[str]:
    """Report lines of the command fidelity table (``render`` turns a frame into markdown); none without rows."""
    table = fidelity_table(rows)
    return [] if table is None else ["## Command fidelity", "", render(table), "", FIDELITY_NOTE, ""]


__all__ = ["SCORE_METRICS", "CHECK_PREFIX", "keypoint_signature", "clip_signature", "ReferenceSignatures",
           "check_names", "metric_names", "fidelity_values", "trace_fidelity", "resolve_family", "fidelity_table",
           "FIDELITY_NOTE",
           "command_fidelity_section"]
