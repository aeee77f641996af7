"""The paper experiments run end to end on tiny clips with random students: rows, artifacts, resume."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lwbc.errors import LwbcError
from lwbc.cli.eval import run_eval
from lwbc.eval.suite import parse_suite

SUITE = """format_version = 1
name = "tinypaper"
[episodes]
length_s = 0.2
[perturbations]
randomization = true
pushes = true
push_interval_s = [0.1, 0.2]
[metrics]
names = ["success", "motion_quality"]
[generalization]
commands = [["similar", "stand_wave", "wave while standing"], ["different", "sway", "jump high"]]
length_s = 0.3
[interpolation]
command_a = "stand wave"
command_b = "sway"
alphas = [0.0, 0.5, 1.0]
length_s = 0.3
[latent]
commands = [["wave", "wave left"], ["wave", "wave right"], ["sway", "sway left"], ["sway", "sway right"]]
mirrors = [["wave left", "wave right"], ["sway left", "sway right"]]
length_s = 0.5
standing_s = 0.2
seeds = 2
[transitions]
sequences = [["stand wave", "sway", "stand wave"], ["sway"]]
hold_s = 0.3
window_s = 0.1
[stability]
length_s = 0.4
"""


@pytest.fixture(scope="module")
def mlp_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random compact MLP student with the 64-d hashing text encoder."""
    import torch

    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg

    torch.manual_seed(1)
    module = make_student(make_student_cfg("mlp", "compact", text_dim=64))
    meta = make_meta("mlp", module.cfg.to_dict(), make_contract(), text_encoder={"id": "hashing:64", "dim": 64})
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "mlp.pt", module, meta)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory, library_path, student_ckpt, mlp_ckpt) -> Path:
    """One run of every experiment for a CVAE and an MLP student."""
    root = tmp_path_factory.mktemp("paper")
    (root / "suite.toml").write_text(SUITE)
    assert run_eval(str(root / "suite.toml"), [str(student_ckpt), str(mlp_ckpt)], out=str(root / "out"),
                    motions=str(library_path)) == 0
    return root


def test_every_experiment_writes_rows_with_experiment_and_category(paper_run) -> None:
    """metrics.csv gains the experiment and category columns the reports group by."""
    rows = pd.read_csv(paper_run / "out" / "metrics.csv", keep_default_na=False)
    assert list(rows.columns)[-2:] == ["experiment", "category"]
    cvae = rows[rows["policy"] == "cvae"]
    assert set(cvae["experiment"]) == {"tracking", "generalization", "interpolation", "latent", "transitions",
                                       "stability"}
    assert "latent" not in set(rows[rows["policy"] == "mlp"]["experiment"])  # an MLP has no latent
    gen = cvae[cvae["experiment"] == "generalization"]
    assert set(gen["category"]) == {"similar", "different"}
    from lwbc.eval.fidelity import ALL_CHECKS

    fidelity = {"command_fidelity", "command_fidelity_pass"} | {f"fidelity_{c}" for c in ALL_CHECKS}
    assert set(gen["metric"]) == {"motion_quality", "retrieval_accuracy", "success", "text_family_match"} | fidelity
    assert set(rows[rows["experiment"] == "interpolation"]["category"]) == {"latent", "text"}


def test_summary_has_per_experiment_aggregates_and_paired_comparisons(paper_run) -> None:
    """by_experiment aggregates carry CIs; the MLP is compared to the CVAE per experiment."""
    summary = json.loads((paper_run / "out" / "summary.json").read_text())
    gen = summary["aggregates"]["cvae"]["by_experiment"]["generalization"]
    quality = gen["motion_quality"]
    assert quality["ci_low"] <= quality["mean"] <= quality["ci_high"] and quality["n"] == 2
    assert set(gen["by_category"]) == {"similar", "different"}
    assert summary["aggregates"]["cvae"]["overall"]["motion_quality"]["n"] == 2  # tracking episodes only
    (comparison,) = summary["comparisons"]
    assert comparison["by_experiment"]["stability"]["success"]["n"] == 2


def test_artifacts_follow_the_contract(paper_run) -> None:
    """latents / interpolation / transitions npz files have the shapes and dtypes the reports read."""
    art = paper_run / "out" / "artifacts"
    lat = np.load(art / "cvae" / "latents.npz")
    assert lat["mu"].dtype == np.float32 and lat["mu"].shape[:1] == lat["command_index"].shape == lat["time_s"].shape
    assert list(lat["mirror_of"]) == [1, 0, 3, 2] and list(lat["categories"]) == ["wave", "wave", "sway", "sway"]
    interp = np.load(art / "mlp" / "interpolation.npz")
    assert interp["com_xy"].shape == (2, 3, 15, 2) and list(interp["method"]) == ["latent", "text"]
    assert np.isnan(interp["com_xy"][0]).all() and np.allclose(interp["com_xy"][1, :, 0], 0.0)
    cvae_interp = np.load(art / "cvae" / "interpolation.npz")
    assert np.isfinite(cvae_interp["com_xy"]).all() and str(cvae_interp["command_a"]) == "stand wave"
    trans = np.load(art / "cvae" / "transitions.npz")
    assert trans["jerk"].shape == trans["command_index"].shape == (2, 45) and trans["fallen"].dtype == bool
    assert list(trans["command_index"][0, ::15]) == [0, 1, 2] and "sway" in list(trans["sequences"])


def test_same_suite_same_seeds_identical_experiment_metrics(paper_run, library_path, student_ckpt, mlp_ckpt) -> None:
    """Rerunning the suite reproduces every experiment number (the CVAE's rows, to keep the test short)."""
    out = paper_run / "again"
    run_eval(str(paper_run / "suite.toml"), [str(student_ckpt)], out=str(out), motions=str(library_path))
    a, b = (pd.read_csv(d / "metrics.csv") for d in (paper_run / "out", out))
    pd.testing.assert_frame_equal(a[a["policy"] == "cvae"].reset_index(drop=True), b)
    assert b["value"].nunique() > 20


def test_resume_reruns_only_unfinished_experiments(paper_run, library_path, student_ckpt, mlp_ckpt) -> None:
    """Dropping an experiment's rows (and a cut-off line) is repaired by --resume to the full result."""
    full = pd.read_csv(paper_run / "out" / "metrics.csv")
    part = paper_run / "part"
    part.mkdir()
    (part / "run.json").write_text((paper_run / "out" / "run.json").read_text())
    kept = full[~((full["experiment"] == "latent") | (full["experiment"] == "stability") & (full["policy"] == "mlp"))]
    (part / "metrics.csv").write_text(kept.to_csv(index=False, na_rep="nan") + "cvae,latent:wave")
    run_eval(str(paper_run / "suite.toml"), [str(student_ckpt), str(mlp_ckpt)], out=str(part),
             motions=str(library_path), resume=True)
    resumed = pd.read_csv(part / "metrics.csv")
    key = ["policy", "episode", "metric"]
    pd.testing.assert_frame_equal(resumed.sort_values(key).reset_index(drop=True),
                                  full.sort_values(key).reset_index(drop=True))


def test_commands_file_replaces_the_generalization_table(tmp_path, library_path, student_ckpt) -> None:
    """--commands FILE is read as 'category, expected_clip, text' rows for a [generalization] suite."""
    suite = tmp_path / "g.toml"
    suite.write_text('format_version = 1\nname = "g"\n[episodes]\nlength_s = 0.1\nclips = ["sway"]\n'
                     '[perturbations]\nrandomization = false\npushes = false\n[metrics]\nnames = ["success"]\n'
                     '[generalization]\nlength_s = 0.2\n')
    table = tmp_path / "unseen.csv"
    table.write_text("# category, expected clip, text\nmoderate, sway, rock from side to side, gently\n")
    run_eval(str(suite), [str(student_ckpt)], out=str(tmp_path / "o"), motions=str(library_path), commands=str(table))
    rows = pd.read_csv(tmp_path / "o" / "metrics.csv", keep_default_na=False)
    gen = rows[rows["experiment"] == "generalization"]
    assert set(gen["command"]) == {"rock from side to side, gently"} and set(gen["category"]) == {"moderate"}
    table.write_text("moderate, no_such_clip, x\n")
    with pytest.raises(LwbcError, match="expected clip 'no_such_clip'.*clips: stand_wave, sway"):
        run_eval(str(suite), [str(student_ckpt)], out=str(tmp_path / "o2"), motions=str(library_path),
                 commands=str(table))


def test_teacher_runs_only_stability(tmp_path, library_path, teacher_ckpt) -> None:
    """Text experiments need a student; a teacher still gets its stability episodes."""
    (tmp_path / "s.toml").write_text(SUITE)
    run_eval(str(tmp_path / "s.toml"), [str(teacher_ckpt)], out=str(tmp_path / "o"), motions=str(library_path))
    rows = pd.read_csv(tmp_path / "o" / "metrics.csv")
    assert set(rows["experiment"]) == {"tracking", "stability"}


def test_experiment_tables_are_strict() -> None:
    """Unknown keys, bad categories and stray mirrors fail with the file, key and choices."""
    head = 'format_version = 1\nname = "t"\n'
    with pytest.raises(LwbcError, match=r"x\.toml: line 4, unknown key 'alpha' in \[interpolation\]; allowed keys: "
                                        r"command_a"):
        parse_suite(head + "[interpolation]\nalpha = [0.5]\n", "x.toml")
    with pytest.raises(LwbcError, match="unknown category 'far'; valid: similar, moderate, different"):
        parse_suite(head + '[generalization]\ncommands = [["far", "walk", "go"]]\n', "x.toml")
    with pytest.raises(LwbcError, match=r"\[latent\] mirrors: 'b' is not one of the \[latent\] commands"):
        parse_suite(head + '[latent]\ncommands = [["w", "a"]]\nmirrors = [["a", "b"]]\n', "x.toml")
    with pytest.raises(LwbcError, match=r"\[generalization\] commands: each row is \[category, expected_clip, text\]"):
        parse_suite(head + '[generalization]\ncommands = [["similar", "walk"]]\n', "x.toml")
    with pytest.raises(LwbcError, match=r"\[interpolation\] alphas must be a non-empty list of numbers in \[0, 1\]"):
        parse_suite(head + "[interpolation]\nalphas = [1.5]\n", "x.toml")


def test_paper_and_smoke_suites_run_every_experiment() -> None:
    """`lwbc eval paper` (and the smoke check) must cover every experiment of the paper."""
    from lwbc.eval.suite import EXPERIMENT_TABLES, load_suite
    from lwbc.motion.builtin import builtin_motion_names

    names = set(builtin_motion_names())
    for suite_name in ("paper", "smoke"):
        suite = load_suite(suite_name)
        assert all(getattr(suite, table) is not None for table in EXPERIMENT_TABLES)
        assert {row[1] for row in suite.generalization.commands} <= names
        assert set(suite.stability.clips) <= names
    paper = load_suite("paper")
    assert len(paper.generalization.commands) >= 15 and paper.stability.length_s == 20.0
    assert len(paper.latent.commands) >= 9 and len({c for c, _ in paper.latent.commands}) >= 4
    assert paper.interpolation.command_a == "a man walks forward briskly"


def test_old_metrics_files_without_experiment_columns_resume(tmp_path, library_path) -> None:
    """A metrics.csv written before the experiments existed is read as tracking rows and upgraded."""
    suite = tmp_path / "t.toml"
    suite.write_text('format_version = 1\nname = "t"\n[episodes]\nlength_s = 0.1\n[perturbations]\n'
                     'randomization = false\npushes = false\n[metrics]\nnames = ["success"]\n')
    out = tmp_path / "o"
    run_eval(str(suite), ["test:reference"], out=str(out), motions=str(library_path))
    full = pd.read_csv(out / "metrics.csv", keep_default_na=False)
    full.iloc[:, :11].to_csv(out / "metrics.csv", index=False)
    run_eval(str(suite), ["test:reference"], out=str(out), motions=str(library_path), resume=True)
    pd.testing.assert_frame_equal(pd.read_csv(out / "metrics.csv", keep_default_na=False), full)
    assert set(full["experiment"]) == {"tracking"}
