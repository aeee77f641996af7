"""training-report progress: curve against CPU-hours and the success of each evaluated snapshot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lwbc.analysis.progress import cpu_hours, write_progress_page
from lwbc.errors import LwbcError
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


def _eval_folder(tmp_path, name: str, checkpoint: str, success: float):
    agg = {"overall": {"success": {"mean": success}, "motion_quality": {"mean": 0.8}},
           "by_difficulty": {"easy": {"success": {"mean": success}}, "hard": {"success": {"mean": 0.0}}},
           "failure_reasons": {"episodes": 4, "succeeded": 1, "fall": {"count": 3, "median_time_s": 1.0}}}
    folder = tmp_path / name
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({
        "policies": [{"name": "test:stand", "source": "test:stand"}, {"name": "teacher", "source": checkpoint}],
        "aggregates": {"teacher": agg, "test:stand": agg}}))
    return str(folder)


def test_progress_rows_follow_the_snapshots_iterations_and_cpu_time(tiny_clips, tmp_path) -> None:
    """Two snapshots at iterations 1 and 3 list in order with the run's CPU-hours by then; a
    checkpoint from after the run's newest state is refused."""
    cfg = make_teacher_train_cfg(num_envs=2, preset="tracker", num_steps_per_env=2, num_mini_batches=1, save_interval=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(1, progress=False)
    early = str(trainer.export_policy(tmp_path / "early.pt"))
    trainer.train(3, progress=False)
    late = str(trainer.export_policy(tmp_path / "late.pt"))
    history = trainer.history
    trainer.close()
    hours = cpu_hours(history)
    assert np.all(np.diff(hours) >= 0) and hours[-1] == pytest.approx(history[-1]["cpu_s_total"] / 3600)
    page = write_progress_page(tmp_path / "run", [_eval_folder(tmp_path, "b", late, 0.5),
                                                  _eval_folder(tmp_path, "a", early, 0.25)], tmp_path / "rep")
    text = page.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| 1 |") or line.startswith("| 3 |")]
    assert [r.split("|")[1].strip() for r in rows] == ["1", "3"]
    assert "25.0 %" in rows[0] and "50.0 %" in rows[1] and "fall 3" in rows[1]
    assert (tmp_path / "rep" / "progress_curve.png").is_file()
    trainer2 = TeacherTrainer(cfg, tiny_clips, tmp_path / "short", "tiny")
    trainer2.train(1, progress=False)
    trainer2.close()
    with pytest.raises(LwbcError, match="not from this run"):
        write_progress_page(tmp_path / "short", [_eval_folder(tmp_path, "c", late, 0.5)], tmp_path / "rep2")


def test_rows_of_an_earlier_page_stay_and_a_re_evaluation_replaces_its_row() -> None:
    """Evaluation folders of earlier sessions are gone; their rows must not be: saved rows stay, a new
    evaluation of the same iteration on the same library replaces its row, another library adds one."""
    from lwbc.analysis.progress import merge_progress_rows

    saved = [{"iteration": 300, "motions": "a.npz", "success": 0.2}, {"iteration": 100, "motions": "a.npz",
                                                                      "success": 0.1}]
    new = [{"iteration": 300, "motions": "a.npz", "success": 0.3}, {"iteration": 300, "motions": "b", "success": 0.4}]
    rows = merge_progress_rows(saved, new)
    assert [(r["iteration"], r["motions"], r["success"]) for r in rows] == [(100, "a.npz", 0.1), (300, "a.npz", 0.3),
                                                                          (300, "b", 0.4)]
    more_seeds = [{"iteration": 300, "motions": "a.npz", "success": 0.25, "episodes": 216}]
    rows = merge_progress_rows(rows, more_seeds)  # a larger evaluation sits beside the smaller one
    assert [(r["iteration"], r["success"]) for r in rows if r["motions"] == "a.npz"] == [(100, 0.1), (300, 0.3),
                                                                                      (300, 0.25)]
