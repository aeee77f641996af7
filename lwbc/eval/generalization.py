"""Unseen-text generalisation: commands never seen in training, scored against the clip a person expects.

Every command names a category (``similar``: a paraphrase of a training caption, ``moderate``: a
different wording or context, ``different``: a semantically distant request) and the library clip
a person would expect. Each (command, seed) episode starts at that clip's first frame and runs
``length_s`` seconds. Metrics per episode:

- ``motion_quality``: :func:`lwbc.eval.metrics.compute_motion_quality` against the expected clip,
  with root-relative keypoints (each side's pelvis subtracted), so a student that walks the right
  way but drifts sideways, or starts its gait a step later, is scored on its pose, not its drift;
  the whole episode counts (a fall scores the lying pose);
- ``retrieval_accuracy``: 1 when the library clip whose :func:`motion_descriptor` is nearest
  (Euclidean) to the rollout's is the expected clip. The descriptor is phase-free, so a gait started
  half a cycle later still matches: mean planar pelvis velocity in the start heading frame (m/s),
  mean yaw rate (rad/s), pelvis height spread (m), and the mean and standard deviation of every
  joint angle (rad); clips are described over their first ``length_s`` seconds;
- ``success``: no fall;
- ``text_family_match``: 1 when the training caption nearest to the command in the student's own
  text-embedding space (cosine similarity, every caption of the library) belongs to a clip of the
  command's family -- whether the encoder places the command where the right behaviour was taught.
  Text robustness is then the command fidelity of the commands it places right: a paraphrase that
  lands nearest the right family must produce that family's behaviour;
- ``command_fidelity``, ``command_fidelity_pass`` and ``fidelity_<check>``: what the robot did over the
  episode against the command family's reference clips (:mod:`lwbc.eval.fidelity`); the family is
  the row's fourth column, or the family of the expected clip.

The command table (suite ``[generalization] commands`` or ``lwbc eval --commands FILE``) has one
command per row: ``category, expected_clip, text`` (a suite row may add ``family``); in a file one
row per line, split at the first two commas (the text may hold commas), blank and ``#`` lines
skipped.
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.eval.command_fidelity import ReferenceSignatures, metric_names, trace_fidelity
from lwbc.eval.drive import (StudentAdapter, Trace, experiment_rows, first_fall_steps, make_free_task, rollout,
                             steps_for, to_heading_frame)
from lwbc.eval.policies import EvalPolicy
from lwbc.eval.fidelity import family_of_clip, family_spec
from lwbc.eval.metrics import compute_motion_quality, compute_success
from lwbc.eval.suite import GENERALIZATION_CATEGORIES, GeneralizationCfg
from lwbc.math import yaw_of_quat
from lwbc.sim.randomization import RandomizationCfg

METRICS: tuple[str, ...] = ("motion_quality", "retrieval_accuracy", "success", "text_family_match")
"""Metrics of every episode; the command fidelity metrics follow the family (:func:`episode_metrics`)."""
TABLE_FORMAT = "'category, expected_clip, text' (category: similar, moderate or different)"


def command_family(row: tuple[str, ...]) -> str:
    """The command family of a table row: its fourth column, else the family of its expected clip."""
    return row[3] if len(row) > 3 and row[3] else family_of_clip(row[1])


def episode_metrics(row: tuple[str, ...], clip_names: list[str]) -> tuple[str, ...]:
    """Every metric an episode of ``row`` writes (the base metrics alone when its family is unknown:
    running the experiment then names the problem)."""
    try:
        return METRICS + metric_names(command_family(row), clip_names)
    except LwbcError:
        return METRICS


def parse_command_table(text: str, source: str) -> tuple[tuple[str, str, str], ...]:
    """Rows ``(category, expected_clip, text)`` of a command table file (see the module docstring)."""
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.strip()
        if not body or body.startswith("#"):
            continue
        parts = [p.strip() for p in body.split(",", 2)]
        if len(parts) != 3 or not all(parts):
            raise LwbcError(f"{source}:{number}: expected {TABLE_FORMAT}, got {body!r}")
        if parts[0] not in GENERALIZATION_CATEGORIES:
            raise LwbcError(f"{source}:{number}: " + choices_message("category", parts[0], GENERALIZATION_CATEGORIES))
        rows.append((parts[0], parts[1], parts[2]))
    if not rows:
        raise LwbcError(f"{source}: the command table holds no row; expected lines {TABLE_FORMAT}")
    return tuple(rows)


SHOWN_CLIPS = 40
"""Library clips an unknown-clip error lists (a large BVH library lists the first ones and its size)."""


def valid_clips_text(names: list[str]) -> str:
    """``valid clips: a, b, ...`` for an error line (at most :data:`SHOWN_CLIPS`, then the count)."""
    shown = ", ".join(names[:SHOWN_CLIPS])
    more = f", ... ({len(names)} in all; lwbc motion info LIB lists them)" if len(names) > SHOWN_CLIPS else ""
    return f"valid clips: {shown}{more}"


def check_command_table(table: tuple[tuple[str, ...], ...], names: list[str], where: str) -> None:
    """Every row's expected clip is in the library and its family is known: one error naming every
    unknown clip (with its command and the nearest valid name) and the valid clips, before any episode."""
    import difflib

    if not table:
        raise LwbcError(f"{where}: [generalization] needs commands (in the suite or --commands FILE)")
    unknown = []
    for row in table:
        clip, text = row[1], row[2]
        if clip not in names and clip not in [u[0] for u in unknown]:
            near = difflib.get_close_matches(clip, names, n=1)
            unknown.append((clip, f"{clip!r} (command {text!r}" + (f"; did you mean {near[0]!r}?)" if near else ")")))
    if unknown:
        what, verb = ("expected clip", "is") if len(unknown) == 1 else ("expected clips", "are")
        raise LwbcError(f"{where}: [generalization] {what} {', '.join(u[1] for u in unknown)} {verb} not in the "
                        f"motion library; {valid_clips_text(names)}")
    for row in table:
        try:
            family_spec(command_family(row), names)
        except LwbcError as err:
            raise LwbcError(f"{where}: [generalization] command {row[2]!r}: {err}") from err


def nearest_caption_families(command_emb: np.ndarray, caption_emb: np.ndarray,
                             caption_clips: list[str]) -> list[str]:
    """The family of the clip whose caption is nearest (cosine) to each command embedding (K, D)."""
    a = np.asarray(command_emb, np.float64)
    b = np.asarray(caption_emb, np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
    return [family_of_clip(caption_clips[j]) for j in np.argmax(a @ b.T, axis=1)]


def motion_descriptor(joint_pos: np.ndarray, root_pos_w: np.ndarray, root_quat_wxyz: np.ndarray,
                      dt_s: float) -> np.ndarray:
    """Phase-free description of a motion (T frames): see the module docstring."""
    q, root = np.asarray(joint_pos, np.float64), np.asarray(root_pos_w, np.float64)
    yaw = np.unwrap(yaw_of_quat(root_quat_wxyz))
    duration_s = max(len(q) - 1, 1) * dt_s
    vel = to_heading_frame(root[-1, :2] - root[0, :2], float(yaw[0])) / duration_s
    yaw_rate = (yaw[-1] - yaw[0]) / duration_s
    return np.concatenate([vel, [yaw_rate, np.std(root[:, 2])], q.mean(axis=0), q.std(axis=0)])


def clip_descriptors(clips: list, steps: int, dt_s: float) -> np.ndarray:
    """(C, D) descriptors of every clip over its first ``steps`` control steps (or all of it)."""
    out = []
    for clip in clips:
        stride = max(1, int(round(dt_s * float(clip.fps))))  # clip frames per control step
        sl = slice(0, min(len(clip.joint_pos), steps * stride + 1), stride)
        out.append(motion_descriptor(clip.joint_pos[sl], clip.root_pos_w[sl], clip.root_quat_wxyz[sl],
                                     stride / float(clip.fps)))
    return np.stack(out)


def retrieve(descriptor: np.ndarray, library: np.ndarray) -> int:
    """Index of the library descriptor nearest to ``descriptor``."""
    return int(np.argmin(np.linalg.norm(library - descriptor[None, :], axis=1)))


def root_relative_quality(trace: Trace, world: int) -> float:
    """Motion quality of one world against its start clip, with pelvis-relative keypoints."""
    keypoint = trace.keypoint_pos_w[world] - trace.base_pos_w[world][:, None, :]
    keypoint_ref = trace.ref_keypoint_pos_w[world] - trace.ref_root_pos_w[world][:, None, :]
    return compute_motion_quality(keypoint, keypoint_ref, trace.joint_pos[world], trace.ref_joint_pos[world])


def episode_ids(cfg: GeneralizationCfg, commands: tuple[tuple[str, ...], ...] | None = None) -> list[str]:
    """Planned episode ids, seed-major."""
    table = commands or cfg.commands
    return [f"gen:{row[2]}#s{seed}" for seed in range(cfg.seeds) for row in table]


def planned_metrics(cfg: GeneralizationCfg, clip_names: list[str],
                    commands: tuple[tuple[str, ...], ...] | None = None) -> set[tuple[str, str]]:
    """Every (episode id, metric) the experiment writes."""
    table = commands or cfg.commands
    return {(f"gen:{row[2]}#s{seed}", m) for seed in range(cfg.seeds) for row in table
            for m in episode_metrics(row, clip_names)}


def run_generalization(cfg: GeneralizationCfg, clips: list, policy: EvalPolicy, seed: int,
                       randomization: RandomizationCfg, where: str, threads: int = 0,
                       commands: tuple[tuple[str, ...], ...] | None = None) -> list[dict[str, object]]:
    """Run every (command, seed) episode; return the rows."""
    table = commands or cfg.commands
    if not table:
        raise LwbcError(f"{where}: [generalization] needs commands (in the suite or --commands FILE)")
    names = [c.name for c in clips]
    check_command_table(table, names, where)  # lwbc eval checks it before any episode too
    adapter = StudentAdapter(policy)
    plan = [(s, row[0], names.index(row[1]), row[2], command_family(row)) for s in range(cfg.seeds) for row in table]
    task = make_free_task(clips, np.array([p[2] for p in plan]), seed, randomization, threads, policy=policy)
    try:
        steps = steps_for(cfg.length_s, task.dt_s)
        emb = adapter.encode([p[3] for p in plan])
        trace = rollout(task, adapter.text_controller(lambda t: emb), steps)
    finally:
        task.close()
    captions = [(cap, c.name) for c in clips for cap in c.captions]
    placed = (nearest_caption_families(emb, adapter.encode([cap for cap, _ in captions]), [n for _, n in captions])
              if captions else [""] * len(plan))
    library = clip_descriptors(clips, steps, trace.dt_s)
    references = ReferenceSignatures(clips)
    survived = first_fall_steps(trace.fallen)
    rows: list[dict[str, object]] = []
    for w, (s, category, clip_index, text, family) in enumerate(plan):
        desc = motion_descriptor(trace.joint_pos[w], trace.base_pos_w[w], trace.base_quat_wxyz[w], trace.dt_s)
        fell = bool(trace.fallen[w].any())
        values = {"motion_quality": root_relative_quality(trace, w),
                  "retrieval_accuracy": float(retrieve(desc, library) == clip_index),
                  "success": compute_success(fell),
                  "text_family_match": float(placed[w] == family) if captions else float("nan")}
        values.update(trace_fidelity(trace, w, family, references))
        rows += experiment_rows(f"gen:{text}#s{s}", text, names[clip_index], str(clips[clip_index].difficulty), s,
                               text, int(survived[w]), fell, category, values)
    return rows


__all__ = ["METRICS", "TABLE_FORMAT", "SHOWN_CLIPS", "valid_clips_text", "check_command_table", "command_family", "episode_metrics", "nearest_caption_families", "parse_command_table", "motion_descriptor",
           "clip_descriptors", "retrieve", "root_relative_quality", "episode_ids",
           "planned_metrics", "run_generalization"]
