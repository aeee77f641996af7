"""``lwbc train student``: distil a teacher checkpoint into a CVAE or MLP student with DAgger."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lwbc.errors import LwbcError, choices_message
from lwbc.text.encoders import TEXT_ENCODER_NAMES

STUDENT_CLIP_START_SHARE = 0.5
"""Default share of the distillation's episodes that start at their clip's first frame, from rest.
An A/B (CVAE, 250 DAgger iterations, two seeds, reports/students/ab.md) against 0 (every episode at
a random phase): the mean command fidelity of the training captions rose in both seeds (+0.070
[0.014, 0.126] and +0.059 [0.018, 0.103], paired over 101 episodes) with tracking success unchanged."""

STUDENT_RANDOMIZATIONS: tuple[str, ...] = ("teacher", "paper")
"""Whose domain randomisation a student is distilled under: its teacher's training record, or the paper's default."""


def teacher_task_settings(teacher: str) -> tuple[float, dict[str, Any]]:
    """The residual scale (rad, first joint) the teacher checkpoint was trained with, and the task
    settings its contract fixes (robot gains, observation set, per-joint scales), plus (key
    ``randomization``) the domain randomisation and pushes it was trained under when its
    checkpoint records them: the tracker teacher learnt under pushes every 1-3 s, the paper's
    default pushes every 10-15 s. The paper applies "the same domain randomization as the
    teacher" to the student, and so does ``train_student`` unless asked for the paper's default
    (a pilot, CVAE at 250 DAgger iterations with 2 seeds each, resolved no difference in tracking
    success between the two; reports/students/ab.md)."""
    from lwbc.policies.checkpoint import contract_of, read_checkpoint
    from lwbc.sim.randomization import randomization_cfg_from_dict
    from lwbc.tasks.tracking import task_overrides_for_contract

    meta, _ = read_checkpoint(teacher)
    if meta["kind"] != "teacher":
        raise LwbcError(f"{meta['source']}: is a {meta['kind']} checkpoint; --teacher needs a teacher "
                        "checkpoint (the teacher.pt written by `lwbc train teacher`)")
    overrides = task_overrides_for_contract(contract_of(meta))
    if len(set(overrides.get("action_scale_per_joint", ()))) <= 1:
        overrides.pop("action_scale_per_joint", None)  # uniform: the paper-era checkpoints and configs
    if overrides.get("observation") == "paper":
        overrides.pop("observation")
    trained_under = meta.get("train_config", {}).get("task", {}).get("randomization")
    if trained_under:
        overrides["randomization"] = randomization_cfg_from_dict(
            trained_under, f"{meta['source']}: train_config task randomization")
    return float(meta["contract"]["action_scale"][0]), overrides


def train_student(teacher: str, arch: str, encoder: str, preset: str, motions: str, out: str,
                  iterations: int = 1000, relative_tracking: bool = True, resume: bool = False,
                  num_envs: int = 64, seed: int = 0, save_interval: int = 25, no_randomization: bool = False,
                  randomization: str = "teacher", cpu_minutes: float | None = None,
                  clip_start_share: float = STUDENT_CLIP_START_SHARE, **overrides: Any) -> dict[str, Any]:
    """Train (or continue) a student by DAgger from ``teacher``; returns the run's result.

    Writes TensorBoard logs to ``OUT/tb``, training states to ``OUT/checkpoints`` and the final
    student checkpoint to ``OUT/<arch>.pt``. ``overrides`` go to ``StudentTrainCfg``.
    ``randomization`` ``teacher`` distils under the randomisation and pushes the teacher was
    trained under (its checkpoint's record; the paper's default when it records none), ``paper``
    under the paper's default; ``cpu_minutes`` stops the run once it has used that much CPU time;
    ``clip_start_share`` of the episodes start at their clip's first frame (``TaskCfg.clip_start_share``).
    """
    if randomization not in STUDENT_RANDOMIZATIONS:
        raise LwbcError(choices_message("student randomisation", randomization, STUDENT_RANDOMIZATIONS))
    if cpu_minutes is not None and not cpu_minutes > 0:
        raise LwbcError(f"--cpu-minutes must be positive, got {cpu_minutes}")
    if encoder not in TEXT_ENCODER_NAMES:
        raise LwbcError(choices_message("text encoder", encoder, TEXT_ENCODER_NAMES))
    if encoder == "clip":  # missing weights are found before torch and the trainer load (seconds)
        from lwbc.text.clip import resolve_clip_weights

        resolve_clip_weights()
    from lwbc.policies.students import PRESET_NAMES, STUDENT_ARCHS
    from lwbc.text.encoders import make_text_encoder
    from lwbc.train.run import resolve_motions, train_with_resume
    from lwbc.train.student import StudentTrainer, make_student_train_cfg

    if arch not in STUDENT_ARCHS:
        raise LwbcError(choices_message("student arch", arch, STUDENT_ARCHS))
    if preset not in PRESET_NAMES:
        raise LwbcError(choices_message("width preset", preset, PRESET_NAMES))
    if iterations < 1:
        raise LwbcError(f"--iterations must be at least 1, got {iterations}")
    from lwbc.outputs import check_output_dir

    check_output_dir(out, "--out", inputs=[teacher, *motions.split(",")])
    scale, teacher_task = teacher_task_settings(teacher)
    if no_randomization or randomization == "paper":
        teacher_task.pop("randomization", None)
    if not 0.0 <= clip_start_share <= 1.0:
        raise LwbcError(f"--clip-start-share must be within [0, 1], got {clip_start_share}")
    teacher_task["clip_start_share"] = float(clip_start_share)  # 0 is also what older runs' states upgrade to
    clips, motions_id = resolve_motions(motions)
    text_encoder = make_text_encoder(encoder)
    cfg = make_student_train_cfg(arch=arch, preset=preset, num_envs=num_envs, seed=seed,
                                 randomize=not no_randomization, action_scale_rad=scale, teacher_task=teacher_task,
                                 relative_tracking=relative_tracking, save_interval=save_interval, **overrides)
    out_dir = Path(out)
    trainer = StudentTrainer(cfg, clips, teacher, text_encoder, out_dir, motions_id)
    history, ckpt = train_with_resume(trainer, resume, iterations, out_dir / f"{arch}.pt",
                                      cpu_budget_s=None if cpu_minutes is None else 60.0 * cpu_minutes)
    last = history[-1] if history else {}
    result = {"iterations": trainer.iteration, "checkpoint": str(ckpt), "arch": arch, "preset": preset,
              "text_encoder": text_encoder.id, "relative_tracking": relative_tracking,
              "loss": last.get("loss"), "kl": last.get("kl"), "action_err_rad": last.get("action_err_rad"),
              "steps_per_s": last.get("steps_per_s"), "cpu_s": last.get("cpu_s_total")}
    return result
