"""reports/teacher and reports/students pages from saved runs and an evaluation summary."""

from __future__ import annotations

import json

import pytest

from lwbc.analysis.training_pages import write_students_report, write_teacher_report
from lwbc.cli.training_report import run_training_report
from lwbc.errors import LwbcError
from lwbc.text.encoders import make_text_encoder
from lwbc.train.student import StudentTrainer, make_student_train_cfg
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


def _agg(mean: float) -> dict:
    return {"mean": mean, "ci_low": mean - 0.1, "ci_high": mean + 0.1, "n": 2}


def _summary(tmp_path, policies: list[str]):
    metrics = {"success": 0.5, "motion_quality": 0.9, "keypoint_error_mm": 100.0}
    aggregates = {p: {"overall": {k: _agg(v) for k, v in metrics.items()},
                      "by_difficulty": {"easy": {k: _agg(v) for k, v in metrics.items()}},
                      "per_item": {"walk": {k: _agg(v) for k, v in metrics.items()}}} for p in policies}
    folder = tmp_path / "eval"
    folder.mkdir()
    suite = {"name": "tracking", "perturbations": {"randomization": True, "randomization_scale": 1.0,
                                                   "pushes": True}}
    (folder / "summary.json").write_text(json.dumps({"aggregates": aggregates, "suite": {"config": suite},
                                                     "seeds": {"seeds": 2, "base_seed": 0}}))
    return folder


def _teacher_runs(tiny_clips, tmp_path):
    cfg = make_teacher_train_cfg(num_envs=2, seed=0, num_steps_per_env=4, save_interval=1,
                                 num_mini_batches=1, num_learning_epochs=1)
    first = TeacherTrainer(cfg, tiny_clips, tmp_path / "first", "tiny")
    first.train(2, progress=False)
    teacher_pt = first.export_policy(tmp_path / "teacher.pt")
    first.close()
    changed = make_teacher_train_cfg(num_envs=2, seed=0, num_steps_per_env=4, save_interval=1,
                                     num_mini_batches=1, num_learning_epochs=2, entropy_coef=0.0)
    second = TeacherTrainer(changed, tiny_clips, tmp_path / "second", "tiny")
    second.warm_start(first.latest_checkpoint())
    second.train(3, progress=False)
    second.close()
    return tmp_path / "second", teacher_pt


def test_teacher_page_lists_both_stages_and_the_tables(tiny_clips, tmp_path) -> None:
    """A warm-started run reports one row per stage, the curve, the evaluation and its files."""
    run, _ = _teacher_runs(tiny_clips, tmp_path)
    page = write_teacher_report(run, _summary(tmp_path, ["teacher", "test:reference"]), tmp_path / "rep")
    text = page.read_text()
    assert "| 0-2 |" in text and "| 2-3 |" in text
    assert "50.0% [40.0%, 60.0%]" in text and "test:reference" in text and "| walk |" in text
    assert (tmp_path / "rep" / "learning_curve.png").is_file() and (tmp_path / "rep" / "summary.json").is_file()


def test_students_page_compares_teacher_and_students(tiny_clips, tmp_path) -> None:
    """Loss curves of each student and one comparison row per policy; a missing policy is named."""
    _, teacher_pt = _teacher_runs(tiny_clips, tmp_path)
    runs = {}
    for arch in ("cvae", "mlp"):
        cfg = make_student_train_cfg(arch, "compact", num_envs=2, seed=0, steps_per_iteration=4,
                                     buffer_capacity=32, batch_size=8, save_interval=1)
        trainer = StudentTrainer(cfg, tiny_clips, teacher_pt, make_text_encoder("hashing"), tmp_path / arch, "tiny")
        trainer.train(2, progress=False)
        trainer.close()
        runs[arch] = tmp_path / arch
    page = write_students_report(runs, _summary(tmp_path, ["teacher", "cvae", "mlp"]), tmp_path / "rep")
    text = page.read_text()
    assert "| cvae | 2 |" in text and "| mlp | 2 |" in text and "| teacher |" in text
    assert "| CPU-hours |" in text and "compute (h)" not in text
    assert "--no-text-normalization" not in text  # these runs standardise their text
    assert (tmp_path / "rep" / "loss_curves.png").is_file()
    (tmp_path / "other").mkdir()
    only_teacher = _summary(tmp_path / "other", ["teacher"])
    with pytest.raises(LwbcError, match="no policy mlp"):
        write_students_report({"mlp": runs["mlp"]}, only_teacher, tmp_path / "rep2")


def test_bad_report_requests_are_one_clear_error(tmp_path) -> None:
    """Students need NAME=DIR; an unknown kind or a folder without a run is named."""
    with pytest.raises(LwbcError, match="NAME=DIR"):
        run_training_report("students", ["somewhere"], str(tmp_path), str(tmp_path / "out"))
    with pytest.raises(LwbcError, match="no training run"):
        run_training_report("teacher", [str(tmp_path)], str(tmp_path), str(tmp_path / "out"))


def test_students_page_from_checkpoints_when_the_runs_are_gone(tmp_path) -> None:
    """Shipped students (no run folders kept) still give the page: iterations and the final loss
    their checkpoints record, the evaluation tables, and no curve claimed."""
    page = write_students_report({"cvae": "cvae", "mlp": "mlp"}, _summary(tmp_path, ["teacher", "cvae", "mlp"]),
                                 tmp_path / "rep")
    text = page.read_text()
    assert "| cvae | 800 |" in text and "not kept" in text and "loss_curves.png" not in text
    # the command that rebuilds a shipped student must reproduce its settings: the flags for the
    # text standardisation and the randomisation follow what its checkpoint records
    from lwbc.policies.checkpoint import read_checkpoint, resolve_checkpoint

    cvae_command = next(line for line in text.splitlines() if line.startswith("lwbc train student") and "cvae" in line)
    trained = read_checkpoint(resolve_checkpoint("cvae"))[0]["train_config"]
    assert ("--no-text-normalization" in cvae_command) == (not trained.get("text_normalization", False))
    paper_pushes = list(trained["task"]["randomization"]["push_interval_s"]) == [10.0, 15.0]
    assert ("--randomization paper" in cvae_command) == paper_pushes
    assert "--motions builtin,bvh:…/cmu" in cvae_command
    share = trained["task"].get("clip_start_share", 0.0)
    assert ("--clip-start-share" in cvae_command) == (share != 0.5)


def test_the_students_training_command_names_the_library_it_was_trained_on() -> None:
    """A page that says how a student was trained must name its motions; the built-in default needs none."""
    from lwbc.analysis.training_pages import motions_option

    assert motions_option("builtin@2") == "" and motions_option("") == ""
    assert motions_option("builtin@2,bvh:cmu@capture2") == " --motions builtin,bvh:…/cmu"
