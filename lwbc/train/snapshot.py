"""A teacher policy checkpoint from a training state (``lwbc export --state``), so any snapshot
of a long run can be evaluated, exported or distilled without resuming the run.

The checkpoint is the one the run itself would have written at that iteration
(:meth:`~lwbc.train.teacher.TeacherTrainer.export_policy`): same weights, contract and
``train_config``. The per-joint action scale comes from the robot model at the run's PD gains,
so a one-world task on the built-in library is built for it; the clips do not enter.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path


def export_teacher_state(state: str | Path, out: str | Path) -> dict:
    """Write the actor of the teacher training state ``state`` (a train_*.pt or a run folder,
    whose newest state is taken) to the policy checkpoint ``out``; returns what was written."""
    from lwbc.outputs import check_output_file
    from lwbc.train.states import resolve_init_from

    source = resolve_init_from(state)
    out = check_output_file(out, "--checkpoint", (".pt",), inputs=[source])
    import torch

    from lwbc.tasks.tracking import TrackingTask
    from lwbc.train.run import resolve_motions
    from lwbc.train.teacher import write_teacher_checkpoint
    from lwbc.train.teacher_cfg import cfg_from_json

    saved = torch.load(source, map_location="cpu", weights_only=True)
    cfg = cfg_from_json(json.loads(saved["config_json"]), str(source))
    clips, _ = resolve_motions("builtin")
    task = TrackingTask(replace(cfg.task, num_envs=1), clips[:1])
    action_scale = task.action_scale.copy()
    task.close()
    parents = json.loads(saved.get("parents_json", "[]"))
    iteration = int(saved["iteration"])
    path = write_teacher_checkpoint(out, saved["alg"]["actor_state_dict"], cfg, iteration, str(saved["motions"]),
                                    parents, action_scale)
    return {"state": str(source), "checkpoint": str(path), "iteration": iteration, "motions": str(saved["motions"])}
