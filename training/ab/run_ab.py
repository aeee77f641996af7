"""One arm of a teacher A/B: a preset, a seed and a total CPU budget, one thread for torch and MuJoCo.

    python training/ab/run_ab.py PRESET SEED CPU_MINUTES MOTIONS OUT_DIR

Runs side by side share the cores fairly with one thread each; a rerun resumes the arm's
newest state and trains until the run's total CPU time reaches the budget.
"""
import dataclasses
import sys
from pathlib import Path

from lwbc.train.run import resolve_motions
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg

preset, seed, minutes, motions, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], Path(sys.argv[5])
clips, motions_id = resolve_motions(motions)
cfg = make_teacher_train_cfg(seed=seed, preset=preset, iterations=100000, save_interval=50,
                             torch_threads=1, collect_torch_threads=1)
cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, threads=1))
trainer = TeacherTrainer(cfg, clips, out, motions_id)
if trainer.latest_checkpoint() is not None:
    trainer.load(trainer.latest_checkpoint())
trainer.train(100000, progress=True, cpu_budget_s=60 * minutes)
trainer.export_policy(out / "teacher.pt")
trainer.close()
print("done", trainer.iteration, trainer.history[-1]["cpu_s_total"])
