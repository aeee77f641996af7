"""The teacher learning-curve report is built from a run's saved files alone."""

from __future__ import annotations

import pytest

from lwbc.analysis.training_report import plot_learning_curve, read_training_history
from lwbc.errors import LwbcError
from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg


def test_curve_from_a_saved_run(tiny_clips, tmp_path) -> None:
    """Two iterations saved to disk give a history, the config and a PNG."""
    cfg = make_teacher_train_cfg(num_envs=2, seed=0, num_steps_per_env=4, save_interval=1,
                                 num_mini_batches=1, num_learning_epochs=1)
    trainer = TeacherTrainer(cfg, tiny_clips, tmp_path / "run", "tiny")
    trainer.train(2, progress=False)
    trainer.close()
    history, config = read_training_history(tmp_path / "run")
    assert [h["iteration"] for h in history] == [1, 2] and config["task"]["num_envs"] == 2
    png = plot_learning_curve(history, tmp_path / "curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_run_is_one_clear_error(tmp_path) -> None:
    """A folder without a run names what is missing."""
    with pytest.raises(LwbcError, match="no training run"):
        read_training_history(tmp_path)


def test_tracking_table_shows_means_and_cis() -> None:
    """The teacher report's table prints each metric as mean [CI] per difficulty."""
    from lwbc.analysis.training_report import tracking_table

    agg = {"mean": 0.5, "ci_low": 0.4, "ci_high": 0.6, "n": 4}
    summary = {"aggregates": {"t": {"overall": {"success": agg}, "by_difficulty": {"easy": {"success": agg}}}}}
    table = tracking_table(summary, "t")
    assert "| overall | 50.0% [40.0%, 60.0%] |" in table and "| easy |" in table and "n/a" in table
