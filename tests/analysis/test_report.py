"""Reports from result folders: the paper's tables side by side, sections per experiment, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lwbc.analysis.report import build_report, unseen_commands_table
from lwbc.eval.results import read_result
from lwbc.cli.report import run_report
from lwbc.errors import LwbcError

COLUMNS = ["policy", "episode", "item", "clip", "difficulty", "seed", "command", "steps", "terminated", "metric",
           "value", "experiment", "category"]


def write_result(out: Path, suite: str = "paper", shift: float = 0.0, artifacts: bool = True,
                 policies: tuple[str, ...] = ("cvae_a", "mlp_b"), old_format: bool = False) -> Path:
    """A small result folder in the contract's format (values from a fixed seed, ``shift`` added)."""
    rng = np.random.default_rng(0)
    rows = []
    for p, policy in enumerate(policies):
        for seed in range(3):
            for clip, diff in (("walk", "easy"), ("jump", "hard")):
                for metric in ("success", "motion_quality"):
                    rows.append([policy, f"{clip}#s{seed}", clip, clip, diff, seed, clip, 50, False, metric,
                                 1.0 if metric == "success" else 0.9 - 0.1 * p + 0.01 * rng.random() + shift,
                                 "tracking", ""])
            if old_format:
                continue
            for cat, q in (("similar", 0.8), ("moderate", 0.7), ("different", 0.5)):
                rows.append([policy, f"gen {cat}#s{seed}", f"gen {cat}", "walk", "easy", seed, f"gen {cat}", 50,
                             False, "motion_quality", q + 0.01 * rng.random() + shift, "generalization", cat])
            rows.append([policy, f"stand#s{seed}", "stand", "walk", "easy", seed, "stand", 1000, seed == 2,
                         "stability", float(seed != 2), "stability", ""])
            for cat in ("latent", "text"):
                rows.append([policy, f"interp {cat}#s{seed}", "interp", "walk", "easy", seed, "walk", 50,
                             cat == "text" and seed == 0, "success", 1.0, "interpolation", cat])
    out.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame(rows, columns=COLUMNS)
    (frame[COLUMNS[:11]] if old_format else frame).to_csv(out / "metrics.csv", index=False)
    summary = {"format_version": 1, "suite": {"name": suite, "path": f"{suite}.toml", "sha256": "ab" * 32},
               "policies": [{"name": n, "kind": "cvae" if n.startswith("cvae") else "mlp", "source": f"{n}.pt",
                             "sha256": "cd" * 32, "text_encoder": "minilm"} for n in policies],
               "motions": "builtin", "episodes_per_policy": 18, "aggregates": {}, "comparisons": []}
    (out / "summary.json").write_text(json.dumps(summary))
    if artifacts and not old_format:
        art = out / "artifacts" / policies[0]
        art.mkdir(parents=True)
        commands = ["walk forward", "raise the left hand", "raise the right hand", "clap"]
        idx = np.repeat(np.arange(4), 30)
        centres = np.array([[0, 0, 0], [3, 0, 0], [-3, 0, 0], [0, 3, 0]], float)
        np.savez(art / "latents.npz", mu=(centres[idx] + rng.normal(0, 0.3, (120, 3))).astype(np.float32),
                 command_index=idx, time_s=np.tile(np.arange(30) * 0.1, 4), commands=np.array(commands),
                 categories=np.array(["walk", "raise_left", "raise_right", "clap"]), mirror_of=np.array([-1, 2, 1, -1]))
        t = np.arange(100) * 0.02
        alpha = np.linspace(0, 1, 3)
        heading = np.radians(90 * alpha)
        com = np.stack([np.stack([np.outer(t, [np.cos(h), np.sin(h)]) for h in heading])] * 2)
        np.savez(art / "interpolation.npz", alpha=alpha, method=np.array(["latent", "text"]), com_xy=com,
                 time_s=t, command_a=np.array("walk forward"), command_b=np.array("shuffle left"))
        cmd = np.stack([(t >= 1.0).astype(int)] * 2)
        jerk = np.ones((2, 100)) + 5.0 * (np.abs(t - 1.0) < 0.1)
        fallen = np.zeros((2, 100), bool)
        fallen[1, 80:] = True
        np.savez(art / "transitions.npz", time_s=t, command_index=cmd, jerk=jerk, action_rate=2 * jerk,
                 fallen=fallen, sequences=np.array(["walk -> wave", "run -> stop"]))
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One report of the full synthetic folder, shared by the tests that only read it."""
    return build_report(write_result(tmp_path_factory.mktemp("full") / "r"))


def test_report_has_paper_tables_side_by_side(built) -> None:
    """The unseen-commands and ablation tables show our numbers next to the paper's."""
    text = built.read_text()
    assert "CLIP+CVAE (paper) | 80.92 % | 69.58 % | 54.62 %" in text
    assert "| CVAE (paper) | No-Symm (paper) | No-Rel (paper) | MLP (paper) |" in text
    assert "99.10 %" in text and "0.107" in text


def test_a_summary_of_another_format_version_is_refused_in_one_line(tmp_path) -> None:
    """summary.json states its format version; a summary of another version is named, not misread."""
    import json

    import pytest

    folder = write_result(tmp_path / "r")
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["format_version"] == 1 and read_result(folder).summary == summary
    (folder / "summary.json").write_text(json.dumps({**summary, "format_version": 2}))
    with pytest.raises(LwbcError, match="summary format_version 2; this lwbc reads format_version 1"):
        read_result(folder)


def test_unseen_table_means_and_ci_from_rows(tmp_path) -> None:
    """Ours are the episodes' mean motion quality per category, as percent with a CI around it."""
    table = unseen_commands_table(read_result(write_result(tmp_path / "r")))
    cell = table.loc[table["model"].str.startswith("cvae_a"), "similar"].item()
    mean, low, high = (float(x) for x in cell.replace("%", "").replace("[", "").replace(",", "").replace("]", "")
                       .split())
    assert 80.0 < mean < 81.0 and low <= mean <= high


def test_report_writes_figures_and_links_them(built) -> None:
    """Every figure the report links exists next to it (relative links)."""
    out = built
    links = [line.split("](")[1].rstrip(")") for line in out.read_text().splitlines() if line.startswith("![")]
    assert {"unseen_commands.png", "tracking.png", "tsne_cvae_a.png", "interpolation_cvae_a.png",
            "transitions_cvae_a.png"} <= set(links)
    assert all((out.parent / link).stat().st_size > 1000 for link in links)


def test_interpolation_heading_follows_alpha(built) -> None:
    """A path bending from forward (alpha 0) to left (alpha 1) is reported as heading 0 -> 90 degrees."""
    text = built.read_text()
    assert "| latent | 0.00 | 0.0 |" in text and "| latent | 1.00 | 90.0 |" in text
    assert "text 1 of 3 episodes" in text


def test_transition_peaks_at_switches_and_falls(built) -> None:
    """The jerk spike at the switch is the switch peak; the steady peak stays at baseline; falls are timed."""
    text = built.read_text()
    assert "| walk -> wave | 1 | 6 | 1 | 12 | 2 | no |" in text
    assert "yes, at 1.60 s" in text


def test_missing_experiments_are_noted(tmp_path) -> None:
    """A tracking-only (old-format) folder still gets a report, with a note per missing experiment."""
    text = build_report(write_result(tmp_path / "r", old_format=True)).read_text()
    assert "## Tracking (per difficulty)" in text and "no `generalization` experiment" in text
    assert "no `artifacts/<policy>/latents.npz`" in text and "no `stability` experiment" in text


def test_student_encoder_is_named_honestly(built) -> None:
    """A MiniLM student is labelled as such, with a note that the paper used CLIP."""
    text = built.read_text()
    assert "minilm (the paper used CLIP)" in text


def test_report_is_deterministic(built) -> None:
    """Rebuilding from the same files gives the same report text."""
    first = built.read_text()
    assert build_report(built.parent).read_text() == first


def test_not_a_result_folder_is_one_message(tmp_path) -> None:
    """A folder without result files is refused, naming how to make one."""
    with pytest.raises(LwbcError, match="not a result folder"):
        read_result(tmp_path)


def test_missing_summary_says_resume(tmp_path) -> None:
    """An unfinished run (metrics.csv but no summary.json) points at --resume."""
    folder = write_result(tmp_path / "r")
    (folder / "summary.json").unlink()
    with pytest.raises(LwbcError, match="summary.json: missing.*--resume"):
        read_result(folder)


def test_wrong_columns_are_refused(tmp_path) -> None:
    """A CSV that is not lwbc's metrics file names the expected columns."""
    folder = write_result(tmp_path / "r")
    (folder / "metrics.csv").write_text("a,b\n1,2\n")
    with pytest.raises(LwbcError, match="expected"):
        read_result(folder)


def test_report_from_real_smoke_run(tmp_path, capsys) -> None:
    """A folder written by lwbc eval itself (test:reference, tiny clips) gets a tracking report."""
    from clipfactory import make_clip

    from lwbc.cli.eval import run_eval
    from lwbc.motion.library import MotionLibrary
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=(make_clip("stand_wave", "easy", 0.4, 0.5, 0.0),))
    suite = tmp_path / "s.toml"
    suite.write_text('format_version = 1\nname = "s"\n[episodes]\nlength_s = 0.2\n[perturbations]\n'
                     'randomization = false\npushes = false\n')
    run_eval(str(suite), ["test:reference"], out=str(tmp_path / "out"), motions=str(lib.save(tmp_path / "m.npz")),
             as_json=True)
    capsys.readouterr()
    assert run_report(str(tmp_path / "out"), as_json=True) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    text = Path(result["report"]).read_text()
    assert "| test:reference | easy | 1 |" in text and "tracking.png" in result["figures"]


def test_paired_comparisons_and_shipped_paths_are_shown_portably(tmp_path) -> None:
    """The report lists each stored paired difference with its CI, and names shipped suites and
    checkpoints by their place in the package rather than by an absolute path."""
    import pandas as pd

    from lwbc.analysis.report import comparisons_section, display_source, display_suite
    from lwbc.eval.results import ResultFolder
    from lwbc.eval.suite import SHIPPED_SUITES_DIR
    from lwbc.policies.checkpoint import SHIPPED_DIR

    diff = {"mean": -0.07, "ci_low": -0.15, "ci_high": 0.0, "n": 58}
    summary = {"comparisons": [{"policy": "mlp", "baseline": "cvae", "difference": {"success": diff},
                                "by_experiment": {"tracking": {"success": diff}}}]}
    lines = comparisons_section(ResultFolder(tmp_path, summary, pd.DataFrame()))
    text = "\n".join(lines)
    assert "### mlp vs cvae" in text and "| tracking | success | 58 | -0.07 [-0.15, 0] |" in text
    assert comparisons_section(ResultFolder(tmp_path, {}, pd.DataFrame())) == []
    assert display_suite(str(SHIPPED_SUITES_DIR / "paper.toml")).startswith("shipped `paper`")
    assert display_suite("/elsewhere/mine.toml") == "`/elsewhere/mine.toml`"
    assert display_source(str(SHIPPED_DIR / "cvae.pt")) == "shipped `cvae` (lwbc/assets/checkpoints/cvae.pt)"
