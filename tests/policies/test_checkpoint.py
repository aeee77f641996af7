"""Self-describing checkpoints: round trips, the stored contract, and every refusal message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.policies import checkpoint as ckpt
from lwbc.policies.checkpoint import FORMAT_VERSION, make_contract, make_meta, read_checkpoint, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.policies.students import make_student, make_student_cfg
from lwbc.policies.teacher import TeacherActor, make_teacher_cfg
from lwbc.robot.g1 import home_joint_pos
from lwbc.robot.joints import JOINT_NAMES_27
from lwbc.sim.layout import PROPRIO_LAYOUT
from lwbc.text.encoders import HashingEncoder

ENC = HashingEncoder(24)


def _save(kind: str, path: Path, seed: int = 0) -> Path:
    torch.manual_seed(seed)
    if kind == "teacher":
        net = TeacherActor(make_teacher_cfg(hidden=(64, 32)))
        meta = make_meta("teacher", net.cfg.to_dict(), make_contract(), train_config={"lr": 1e-3})
    else:
        net = make_student(make_student_cfg(kind, "compact", ENC.dim))
        meta = make_meta(kind, net.cfg.to_dict(), make_contract(), ENC, train_config={"lr": 1e-5})
    return save_checkpoint(path, net, meta)


def _obs(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"proprio": rng.standard_normal((n, 90)).astype(np.float32),
            "teacher_state": rng.standard_normal((n, 175)).astype(np.float32),
            "reference": rng.standard_normal((n, 141)).astype(np.float32),
            "text": ["wave"] * n}


@pytest.mark.parametrize("kind", ["teacher", "cvae", "mlp"])
def test_round_trip_gives_equal_actions(kind: str, tmp_path: Path) -> None:
    """A reloaded checkpoint, rebuilt from metadata alone, acts exactly like the network that was saved."""
    from lwbc.policies.students import StudentPolicy
    from lwbc.policies.teacher import TeacherPolicy

    torch.manual_seed(0)
    if kind == "teacher":
        net = TeacherActor(make_teacher_cfg(hidden=(64, 32)))
        meta = make_meta(kind, net.cfg.to_dict(), make_contract())
        before = TeacherPolicy(net, meta)
    else:
        net = make_student(make_student_cfg(kind, "compact", ENC.dim))
        meta = make_meta(kind, net.cfg.to_dict(), make_contract(), ENC)
        before = StudentPolicy(net, meta, encoder=ENC)
    with torch.no_grad():  # non-default statistics, so the normaliser's round trip is checked too
        net.obs_normalizer._mean.normal_()
        net.obs_normalizer._std.uniform_(0.5, 2.0)
    save_checkpoint(tmp_path / f"{kind}.pt", net, meta)
    after = load_policy(tmp_path / f"{kind}.pt", encoder=None if kind == "teacher" else ENC)
    for step in range(3):
        obs = _obs(3, seed=step)
        expected = before.act(obs)
        np.testing.assert_array_equal(after.act(obs), expected)
    assert after.kind == kind and expected.shape == (3, 27) and expected.dtype == np.float32


def test_file_holds_only_tensors_and_json(tmp_path: Path) -> None:
    """weights_only loading works and nothing but tensors and one JSON string is stored."""
    path = _save("cvae", tmp_path / "c.pt")
    blob = torch.load(path, weights_only=True)
    assert set(blob) == {"lwbc_meta_json", "state_dict"}
    assert all(isinstance(v, torch.Tensor) for v in blob["state_dict"].values())
    json.loads(blob["lwbc_meta_json"])


def test_metadata_carries_the_full_contract(tmp_path: Path) -> None:
    """Evaluation and deployment need joint order, layouts, rates, action map and encoder from the file."""
    meta, _ = read_checkpoint(_save("cvae", tmp_path / "c.pt"))
    c = meta["contract"]
    assert meta["format_version"] == FORMAT_VERSION and meta["kind"] == "cvae"
    assert meta["created_by"].startswith("lwbc ")
    assert c["joint_names"] == list(JOINT_NAMES_27)
    assert c["layouts"]["proprio"] == [list(b) for b in PROPRIO_LAYOUT]
    assert set(c["layouts"]) == {"proprio", "teacher_state", "privileged", "reference"}
    assert (c["history_rate_hz"], c["history_steps"], c["control_rate_hz"]) == (10.0, 20, 50.0)
    np.testing.assert_allclose(c["action_offset_rad"], home_joint_pos(JOINT_NAMES_27))
    assert c["action_scale"] == [0.25] * 27
    assert meta["text_encoder"] == {"id": "hashing:24", "dim": 24}
    assert meta["arch"]["preset"] == "compact" and meta["arch"]["latent_dim"] == 128
    assert meta["train_config"] == {"lr": 1e-5}


def test_unknown_format_version_names_both(tmp_path: Path) -> None:
    """A file from a newer lwbc is refused with both versions named, not misread."""
    path = _save("mlp", tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["lwbc_meta_json"])
    meta.update(format_version=99, created_by="lwbc 9.0.0")
    blob["lwbc_meta_json"] = json.dumps(meta)
    torch.save(blob, path)
    with pytest.raises(LwbcError, match=r"format version 99 \(written by lwbc 9.0.0\) cannot be read by lwbc "
                                        rf"\S+, which reads format version {FORMAT_VERSION}"):
        load_policy(path, encoder=ENC)


def test_missing_file(tmp_path: Path) -> None:
    """A wrong path names the file and the shipped names that could be used instead."""
    with pytest.raises(LwbcError, match=r"nothere.pt: checkpoint file not found \(or use a shipped name: teacher, cvae, mlp\)"):
        load_policy(tmp_path / "nothere.pt")


def test_not_a_checkpoint(tmp_path: Path) -> None:
    """Arbitrary files and foreign torch files are refused as non-checkpoints."""
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"definitely not a zip")
    with pytest.raises(LwbcError, match="junk.pt: not an lwbc checkpoint"):
        load_policy(junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(LwbcError, match="foreign.pt: not an lwbc checkpoint"):
        load_policy(foreign)


def test_shipped_name_lists_what_is_shipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """load_policy('cvae') resolves lwbc/assets/checkpoints, and says which names exist when absent."""
    monkeypatch.setattr(ckpt, "SHIPPED_DIR", tmp_path)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(LwbcError, match="no shipped checkpoint 'cvae'.*shipped: none yet"):
        load_policy("cvae")
    _save("teacher", tmp_path / "teacher.pt")
    with pytest.raises(LwbcError, match="shipped: teacher "):
        load_policy("cvae")
    assert load_policy("teacher").kind == "teacher"


def test_encoder_mismatch_on_load(tmp_path: Path) -> None:
    """Attaching a different text encoder than the one trained with fails at load time."""
    path = _save("cvae", tmp_path / "c.pt")
    with pytest.raises(LwbcError, match="trained with text encoder 'hashing:24'.*uses 'hashing:48'"):
        load_policy(path, encoder=HashingEncoder(48))


def test_weights_that_do_not_fit_are_refused(tmp_path: Path) -> None:
    """Metadata and tensors must agree; a doctored file is reported, not half-loaded."""
    path = _save("mlp", tmp_path / "m.pt")
    blob = torch.load(path, weights_only=True)
    blob["state_dict"].pop(next(iter(blob["state_dict"])))
    torch.save(blob, path)
    with pytest.raises(LwbcError, match="weights do not fit the described network"):
        load_policy(path)


def test_unknown_arch_key_is_named(tmp_path: Path) -> None:
    """A strict parse of the arch block names the bad key and the valid ones."""
    path = _save("teacher", tmp_path / "t.pt")
    blob = torch.load(path, weights_only=True)
    meta = json.loads(blob["lwbc_meta_json"])
    meta["arch"]["depth"] = 3
    blob["lwbc_meta_json"] = json.dumps(meta)
    torch.save(blob, path)
    with pytest.raises(LwbcError, match=r"t.pt: arch: unknown key\(s\) depth; valid: state_dim"):
        load_policy(path)


def test_save_refuses_metadata_of_another_network(tmp_path: Path) -> None:
    """Saving with metadata that does not describe the module would make an unloadable file."""
    net = make_student(make_student_cfg("mlp", "compact", ENC.dim))
    other = make_student_cfg("cvae", "compact", ENC.dim)
    with pytest.raises(LwbcError, match="does not describe the module"):
        save_checkpoint(tmp_path / "x.pt", net, make_meta("cvae", other.to_dict(), make_contract(), ENC))


def test_meta_checks_encoder_dim() -> None:
    """A student's text input size must equal its encoder's dimension."""
    cfg = make_student_cfg("cvae", "compact", 384)
    with pytest.raises(LwbcError, match="'hashing:24' is 24-d but the cvae network takes 384-d"):
        make_meta("cvae", cfg.to_dict(), make_contract(), ENC)


def _with_reversed_joints(source: str, out: Path) -> Path:
    """The checkpoint ``source`` with its contract's joint order reversed (another robot wiring)."""
    blob = torch.load(ckpt.resolve_checkpoint(source), weights_only=True)
    meta = json.loads(blob[ckpt.META_KEY])
    meta["contract"]["joint_names"] = meta["contract"]["joint_names"][::-1]
    blob[ckpt.META_KEY] = json.dumps(meta)
    torch.save(blob, out)
    return out


@pytest.mark.parametrize("kind", ["teacher", "cvae"])
def test_every_loader_refuses_another_joint_order(kind: str, tmp_path: Path) -> None:
    """load_policy (lwbc run, the viewer, eval) and the student trainer's teacher loader check the
    contract: a policy wired for another joint order is refused in one line, not run."""
    from lwbc.train.student import load_teacher

    bad = _with_reversed_joints(kind, tmp_path / f"{kind}.pt")
    with pytest.raises(LwbcError, match="observation contract does not match this lwbc: joint_names"):
        load_policy(bad)
    if kind == "teacher":
        with pytest.raises(LwbcError, match="observation contract does not match this lwbc: joint_names"):
            load_teacher(bad, 0.25)
    load_policy(kind)  # the shipped one passes
