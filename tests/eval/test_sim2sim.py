"""`lwbc eval --mjcf`: evaluation on an external G1 model, named in summary.json and in the MCAP rollouts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lwbc.cli.eval import run_eval
from lwbc.robot.external import mjcf_sha256
from lwbc.robot.variant import write_variant_mjcf

SUITE = """format_version = 1
name = "tiny"
[episodes]
length_s = 0.4
seeds = 1
[perturbations]
randomization = false
pushes = false
[metrics]
names = ["success", "keypoint_error_mm"]
[recording]
mcap = true
"""


def test_eval_on_variant_names_the_model(tmp_path: Path, library_path: Path, teacher_ckpt: Path,
                                         capsys: pytest.CaptureFixture) -> None:
    """The run uses the variant (its mass in the result) and records path and SHA-256 in summary.json and MCAP."""
    from lwbc.eval.recording import read_rollout

    variant = tmp_path / "variant.xml"
    write_variant_mjcf(variant)
    suite = tmp_path / "tiny.toml"
    suite.write_text(SUITE)
    assert run_eval(str(suite), [str(teacher_ckpt)], out=str(tmp_path / "out"), motions=str(library_path),
                    as_json=True, mjcf=str(variant)) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["robot"]["sha256"] == mjcf_sha256(variant)
    assert result["robot"]["model"] == "unitree_g1_27dof_variant_seed0" and result["robot"]["physics_hz"] == 250.0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["robot"]["mjcf"] == str(variant.resolve())
    mcap = sorted((tmp_path / "out" / "mcap").rglob("*.mcap"))[0]
    head = read_rollout(mcap).records["lwbc"]
    assert head["robot_mjcf_sha256"] == mjcf_sha256(variant)


def test_builtin_run_names_the_builtin_model(tmp_path: Path, library_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Without --mjcf the result says the built-in G1 was used."""
    suite = tmp_path / "tiny.toml"
    suite.write_text(SUITE.replace("mcap = true", "mcap = false"))
    assert run_eval(str(suite), ["test:stand"], out=str(tmp_path / "out"), motions=str(library_path), as_json=True) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["robot"] == {"model": "unitree_g1_27dof", "mjcf": None, "sha256": None}
