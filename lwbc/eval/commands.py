"""Training-caption fidelity: every caption of the library as a text-only command, scored against its own clip.

The generalisation experiment asks whether *unseen* text is followed; this experiment asks the
prior question, whether the student does what its *training* captions say. For every clip of the
library that has captions (``[commands] clips``, empty: all of them), for each of its first
``captions_per_clip`` captions (0: all) and each seed, one episode starts at the clip's first frame
and runs the clip's duration (at most ``max_length_s``) with the caption as the only input. Metrics
per episode, over that span:

- ``command_fidelity``, ``command_fidelity_pass`` and ``fidelity_<check>``: the rollout's behaviour
  signature against the signature of *its own clip* alone (not the best clip of the family), with
  the checks of the clip's family (:data:`lwbc.eval.fidelity.FAMILIES`; a clip outside the table,
  e.g. a CMU clip, is checked on every aspect);
- ``motion_quality``: the paper's kernel against the clip, with pelvis-relative keypoints
  (:func:`lwbc.eval.generalization.root_relative_quality`'s convention);
- ``success``: no fall.

Students follow the caption alone. The test controllers (``test:kinematic``, ``test:stand``, ...)
also run, acting on the episode's clip as they do in tracking: the experiment's own regression
tests (kinematic playback of every clip must pass every caption; a robot on a stand must fail
every caption of a clip that travels or turns).

The ``category`` column is the clip's loader (``builtin``, ``bvh``, ``humanml3d``), so reports show
the built-in and the captured clips apart; ``item`` is the caption.
"""

from __future__ import annotations

import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.command_fidelity import ReferenceSignatures, SCORE_METRICS, CHECK_PREFIX, fidelity_values, \
    keypoint_signature
from lwbc.eval.drive import StudentAdapter, experiment_rows, make_free_task, policy_controller, rollout, steps_for
from lwbc.eval.fidelity import compare_signatures, family_of_clip, family_spec
from lwbc.eval.metrics import compute_motion_quality, compute_success
from lwbc.eval.policies import EvalPolicy, StudentEval
from lwbc.eval.suite import CommandsCfg
from lwbc.sim.randomization import RandomizationCfg

BASE_METRICS: tuple[str, ...] = ("motion_quality", "success")
"""Metrics every episode gets besides command fidelity."""


def caption_plan(cfg: CommandsCfg, clips: list, where: str = "suite") -> list[tuple[int, int, int, str]]:
    """``(seed, clip index, caption index, caption)`` of every episode, seed-major, clip order of the library."""
    names = [c.name for c in clips]
    unknown = [c for c in cfg.clips if c not in names]
    if unknown:
        raise LwbcError(f"{where}: [commands] clips: clip {unknown[0]!r} is not in the motion library; clips: "
                        f"{', '.join(names[:30])}")
    chosen = [i for i, c in enumerate(clips) if (not cfg.clips or c.name in cfg.clips) and c.captions]
    if not chosen:
        raise LwbcError(f"{where}: [commands]: no clip of the motion library has a caption to run")
    plan = []
    for seed in range(cfg.seeds):
        for i in chosen:
            captions = clips[i].captions[:cfg.captions_per_clip] if cfg.captions_per_clip else clips[i].captions
            plan += [(seed, i, k, text) for k, text in enumerate(captions)]
    return plan


def episode_id(clip: str, caption_index: int, seed: int) -> str:
    """Episode id of one caption rollout (the caption itself is the row's ``item``)."""
    return f"cmd:{clip}:{caption_index}#s{seed}"


def metrics_of(clip: str, clip_names: list[str]) -> tuple[str, ...]:
    """Every metric an episode of ``clip`` writes."""
    checks = family_spec(family_of_clip(clip), clip_names).checks
    return BASE_METRICS + SCORE_METRICS + tuple(CHECK_PREFIX + c for c in checks)


def planned_metrics(cfg: CommandsCfg, clips: list, where: str = "suite") -> set[tuple[str, str]]:
    """Every (episode id, metric) the experiment writes."""
    names = [c.name for c in clips]
    return {(episode_id(names[i], k, s), m) for s, i, k, _ in caption_plan(cfg, clips, where)
            for m in metrics_of(names[i], names)}


def _loader(clip) -> str:
    """The loader that made a clip (``builtin``, ``bvh``, ...; '' when the library does not say)."""
    source = getattr(clip, "source", None)
    return str(source.get("loader", "")) if isinstance(source, dict) else ""


def _span_quality(trace, world: int, steps: int) -> float:
    """Pelvis-relative motion quality of the first ``steps`` steps of one world."""
    keypoint = trace.keypoint_pos_w[world, :steps] - trace.base_pos_w[world, :steps, None, :]
    keypoint_ref = trace.ref_keypoint_pos_w[world, :steps] - trace.ref_root_pos_w[world, :steps, None, :]
    return compute_motion_quality(keypoint, keypoint_ref, trace.joint_pos[world, :steps],
                                  trace.ref_joint_pos[world, :steps])


def run_commands(cfg: CommandsCfg, clips: list, policy: EvalPolicy, seed: int, randomization: RandomizationCfg,
                 where: str = "suite", threads: int = 0) -> list[dict[str, object]]:
    """Run every (caption, seed) episode of the library in one batch; return the rows."""
    plan = caption_plan(cfg, clips, where)
    names = [c.name for c in clips]
    texts = [p[3] for p in plan]
    task = make_free_task(clips, np.array([p[1] for p in plan]), seed, randomization, threads, policy=policy)
    try:
        spans = [min(steps_for(float(clips[i].duration_s), task.dt_s), steps_for(cfg.max_length_s, task.dt_s))
                 for _, i, _, _ in plan]
        if isinstance(policy, StudentEval):
            adapter = StudentAdapter(policy)
            emb = adapter.encode(texts)
            controller = adapter.text_controller(lambda t: emb)
        else:  # a test controller acts on the episode's clip, an oracle that knows what each caption means
            controller = policy_controller(policy, task, texts)
        trace = rollout(task, controller, max(spans))
    finally:
        task.close()
    references = ReferenceSignatures(clips)
    rows: list[dict[str, object]] = []
    for w, ((s, i, k, text), steps) in enumerate(zip(plan, spans)):
        clip = clips[i]
        checks = family_spec(family_of_clip(clip.name), names).checks
        fell = bool(trace.fallen[w, :steps].any())
        sig = keypoint_signature(trace.base_pos_w[w, :steps], trace.base_quat_wxyz[w, :steps],
                                 trace.keypoint_pos_w[w, :steps], trace.dt_s, trace.fallen[w, :steps])
        fid = compare_signatures(sig, references.signature(clip.name, steps, trace.dt_s), checks, clip.name)
        values = {"motion_quality": _span_quality(trace, w, steps), "success": compute_success(fell)}
        values.update(fidelity_values(fid, checks))
        survived = int(np.argmax(trace.fallen[w, :steps]) + 1) if fell else steps
        rows += experiment_rows(episode_id(clip.name, k, s), text, clip.name, str(clip.difficulty), s, text,
                                survived, fell, _loader(clip), values)
    return rows


__all__ = ["BASE_METRICS", "caption_plan", "episode_id", "metrics_of", "planned_metrics", "run_commands"]
