"""ONNX export: parity with torch, metadata, ONNX files as interchangeable policies, the CLI entry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.cli.export import run_export
from lwbc.policies import export as ex
from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.policies.students import make_student, make_student_cfg
from lwbc.policies.teacher import TeacherActor, make_teacher_cfg
from lwbc.text.encoders import HashingEncoder

ENC = HashingEncoder(24)


def _checkpoint(kind: str, path: Path) -> Path:
    torch.manual_seed(0)
    if kind.startswith("teacher"):
        net = TeacherActor(make_teacher_cfg())
        offset = "reference_joint_pos" if kind == "teacher_residual" else "home"
        meta = make_meta("teacher", net.cfg.to_dict(), make_contract(action_offset=offset))
    else:
        net = make_student(make_student_cfg(kind, "compact", ENC.dim))
        meta = make_meta(kind, net.cfg.to_dict(), make_contract(), ENC)
    return save_checkpoint(path, net, meta)


@pytest.fixture(scope="module", params=["teacher", "teacher_residual", "cvae", "mlp"])
def exported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, Path, str]:
    """A checkpoint of each kind exported through ``run_export`` (the ``lwbc export`` entry point)."""
    import contextlib
    import io

    kind = request.param
    tmp = tmp_path_factory.mktemp(kind)
    ckpt = _checkpoint(kind, tmp / f"{kind}.pt")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert run_export(str(ckpt), str(tmp / f"{kind}.onnx"), as_json=True) == 0
    return kind, ckpt, tmp / f"{kind}.onnx", out.getvalue()


def test_parity_within_tolerance(exported) -> None:
    """onnxruntime reproduces torch to 1e-5, and the reported difference is the measured one."""
    _, _, _, stdout = exported
    result = json.loads(stdout.strip().splitlines()[-1])
    assert 0.0 <= result["max_abs_diff"] <= 1e-5 and result["opset"] >= 17


def test_metadata_props_hold_the_contract(exported) -> None:
    """The ONNX file alone carries kind, joint order and action map for deployment."""
    import onnx

    kind, _, onnx_path, _ = exported
    props = {p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}
    meta = json.loads(props["lwbc_meta"])
    assert props["lwbc_kind"] == kind.split("_")[0] == meta["kind"]
    assert meta["contract"]["joint_names"] == list(make_contract().joint_names)
    assert (meta["text_encoder"] is None) == kind.startswith("teacher")


def test_onnx_policy_acts_like_the_checkpoint(exported) -> None:
    """An ONNX file is interchangeable with its checkpoint in evaluation (same targets, same latent)."""
    kind, ckpt, onnx_path, _ = exported
    encoder = None if kind.startswith("teacher") else ENC
    torch_policy, onnx_policy = load_policy(ckpt, encoder=encoder), load_policy(onnx_path, encoder=encoder)
    rng = np.random.default_rng(1)
    for _ in range(6):
        obs = {"proprio": rng.standard_normal((5, 90)).astype(np.float32),
               "teacher_state": rng.standard_normal((5, 175)).astype(np.float32),
               "reference": rng.standard_normal((5, 141)).astype(np.float32), "text": "wave",
               "reference_joint_pos": rng.standard_normal((5, 27)).astype(np.float32)}
        np.testing.assert_allclose(onnx_policy.act(obs), torch_policy.act(obs), rtol=0, atol=1e-5)
        if kind == "cvae":
            np.testing.assert_allclose(onnx_policy.latent(), torch_policy.latent(), rtol=0, atol=1e-5)
        else:
            assert onnx_policy.latent() is None


def test_a_residual_teachers_targets_add_to_the_reference_angles(tmp_path: Path) -> None:
    """The tracking teacher's exported targets are reference_joint_pos + scale * raw, in torch and
    ONNX alike; without the reference angles the policy refuses to act."""
    from lwbc.policies.checkpoint import read_checkpoint
    from lwbc.policies.loading import build_module

    ckpt = _checkpoint("teacher_residual", tmp_path / "t.pt")
    ex.export_onnx(build_module(*read_checkpoint(ckpt)), read_checkpoint(ckpt)[0], tmp_path / "t.onnx")
    rng = np.random.default_rng(2)
    obs = {"teacher_state": rng.standard_normal((3, 175)).astype(np.float32),
           "reference": rng.standard_normal((3, 141)).astype(np.float32)}
    base = load_policy(ckpt).act({**obs, "reference_joint_pos": np.zeros((3, 27), np.float32)})
    shifted = np.full((3, 27), 0.1, np.float32)
    for policy in (load_policy(ckpt), load_policy(tmp_path / "t.onnx")):
        np.testing.assert_allclose(policy.act({**obs, "reference_joint_pos": shifted}), base + 0.1, atol=1e-5)
        with pytest.raises(LwbcError, match="reference_joint_pos"):
            policy.act(obs)


def test_parity_failure_is_loud(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """If onnxruntime disagreed with torch, export must fail rather than ship a wrong file."""
    from lwbc.policies.checkpoint import read_checkpoint
    from lwbc.policies.loading import build_module

    meta, state = read_checkpoint(_checkpoint("teacher", tmp_path / "t.pt"))
    monkeypatch.setattr(ex, "PARITY_TOL", -1.0)
    with pytest.raises(LwbcError, match="onnxruntime differs from torch by"):
        ex.export_onnx(build_module(meta, state), meta, tmp_path / "t.onnx")


def test_foreign_onnx_is_refused(tmp_path: Path) -> None:
    """An ONNX file without lwbc metadata cannot be driven as a policy."""
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)]), str(tmp_path / "f.onnx"))
    with pytest.raises(LwbcError, match="f.onnx: not an lwbc export"):
        load_policy(tmp_path / "f.onnx")


def test_parity_inputs_follow_the_networks_normaliser() -> None:
    """Parity inputs are drawn around the normaliser's mean and std, where a trained policy works."""
    net = make_student(make_student_cfg("mlp", "compact", ENC.dim))
    net.obs_normalizer._mean.fill_(5.0)
    net.obs_normalizer._std.fill_(0.01)
    meta = make_meta("mlp", net.cfg.to_dict(), make_contract(), ENC)
    sample = ex.example_inputs(meta, batch=64)
    ex.scale_to_normaliser(net, meta, sample)
    assert abs(float(sample["proprio"].mean()) - 5.0) < 0.01 and float(sample["proprio"].std()) < 0.02
    assert abs(float(sample["history"].mean()) - 5.0) < 0.01


@pytest.mark.parametrize("name", ["teacher", "cvae", "mlp"])
def test_shipped_checkpoints_export_within_tolerance(name: str, tmp_path: Path) -> None:
    """Every checkpoint that ships with lwbc loads by name and exports to ONNX with parity."""
    from lwbc.policies.checkpoint import read_checkpoint, shipped_names
    from lwbc.policies.loading import build_module

    if name not in shipped_names():
        pytest.skip(f"no shipped {name} checkpoint in this checkout")
    meta, state = read_checkpoint(name)
    result = ex.export_onnx(build_module(meta, state), meta, tmp_path / f"{name}.onnx")
    assert result["kind"] == name and result["max_abs_diff"] <= 1e-5
    if name == "teacher":
        assert meta["contract"]["action_offset"] == "reference_joint_pos"
