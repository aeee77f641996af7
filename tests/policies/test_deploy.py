"""Deployable ONNX (metadata a motor stack needs, a torch-free 5 s rollout) and rsl-rl's checkpoint layout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lwbc.cli import main
from lwbc.policies import export as ex
from lwbc.policies.checkpoint import make_contract, make_meta, read_checkpoint, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.errors import LwbcError
from lwbc.policies.deploy import DEPLOY_KEYS, read_deployment
from lwbc.policies.teacher import TeacherActor, make_teacher_cfg
from lwbc.robot.g1 import make_g1_cfg, pd_gains

ROLLOUT_SCRIPT = r"""
import sys, numpy as np
from lwbc.policies.deploy import rollout_mujoco
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
onnx_path, emb_path, out_path = sys.argv[1:4]
# built at another leg frequency on purpose: the gains that drive it must come from the metadata
model = build_g1_model(make_g1_cfg(leg_natural_freq_hz=17.0, visuals=False))
trace = rollout_mujoco(onnx_path, model, np.load(emb_path), seconds=5.0)
np.savez(out_path, **trace)
assert "torch" not in sys.modules, "the deployment path imported torch"
assert "onnxruntime" in sys.modules
print("ok", len(trace["targets"]))
"""


@pytest.fixture(scope="module")
def cvae_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped CVAE student exported to ONNX."""
    out = tmp_path_factory.mktemp("deploy") / "cvae.onnx"
    meta, state = read_checkpoint("cvae")
    ex.export_onnx(ex.build_module(meta, state), meta, out)
    return out


def test_metadata_has_every_deployment_key(cvae_onnx: Path) -> None:
    """Joint order, gains, default pose, scale, period, observation layout and the text input are all written."""
    dep = read_deployment(cvae_onnx)
    assert set(DEPLOY_KEYS) <= set(dep)
    meta, _ = read_checkpoint("cvae")
    assert dep["joint_names"] == meta["contract"]["joint_names"]
    assert dep["default_joint_pos"] == pytest.approx(meta["contract"]["action_offset_rad"])
    assert dep["action_scale"] == pytest.approx(meta["contract"]["action_scale"])
    assert dep["control_period_s"] == pytest.approx(0.02)
    assert dep["observation_names"] == ["history", "text_emb", "proprio"]
    assert sum(n for _, n in dep["observation_layouts"]["proprio"]) == 90
    assert dep["history"]["steps"] == 20 and dep["history"]["stride_control_steps"] == 5
    assert dep["text_encoder"] == meta["text_encoder"]["id"] and "outside the graph" in dep["text_embedding"]


def test_deployment_metadata_of_another_version_is_refused(cvae_onnx: Path, tmp_path: Path) -> None:
    """A runtime must not guess at metadata whose meaning may have changed: another version is one line."""
    import onnx

    model = onnx.load(str(cvae_onnx))
    for prop in model.metadata_props:
        if prop.key == "deploy_format_version":
            prop.value = "2"
    onnx.save(model, str(tmp_path / "v2.onnx"))
    with pytest.raises(LwbcError, match="deployment metadata version 2; this lwbc reads version 1"):
        read_deployment(tmp_path / "v2.onnx")


def test_gains_are_the_contract_leg_frequency_gains(tmp_path: Path) -> None:
    """A 10 Hz-leg teacher's file carries the 10 Hz gains (not the model default 30 Hz), per joint in action order."""
    torch.manual_seed(0)
    net = TeacherActor(make_teacher_cfg(hidden=(16,)))
    contract = make_contract(action_offset="reference_joint_pos", leg_natural_freq_hz=10.0)
    ckpt = save_checkpoint(tmp_path / "t.pt", net, make_meta("teacher", net.cfg.to_dict(), contract))
    meta, state = read_checkpoint(ckpt)
    ex.export_onnx(ex.build_module(meta, state), meta, tmp_path / "t.onnx")
    dep = read_deployment(tmp_path / "t.onnx")
    cfg = make_g1_cfg(leg_natural_freq_hz=10.0)
    want = np.array([pd_gains(n, cfg) for n in contract.joint_names])
    assert np.allclose(dep["joint_stiffness"], want[:, 0]) and np.allclose(dep["joint_damping"], want[:, 1])
    assert not np.allclose(dep["joint_stiffness"], [pd_gains(n, make_g1_cfg())[0] for n in contract.joint_names])
    assert dep["action_offset"] == "reference_joint_pos" and dep["history"] is None and dep["text_encoder"] == "none"


def test_onnx_drives_5s_without_torch_and_matches_torch(cvae_onnx: Path, tmp_path: Path) -> None:
    """A subprocess with onnxruntime + numpy + MuJoCo only (torch never imported) runs 250 steps; torch, fed the
    same observations, gives the same actions within 1e-4."""
    from lwbc.eval.provenance import encoder_for

    meta, _ = read_checkpoint("cvae")
    emb = np.asarray(encoder_for(meta).encode(["walk forward"]), np.float32)[0]
    np.save(tmp_path / "emb.npy", emb)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    done = subprocess.run([sys.executable, "-c", ROLLOUT_SCRIPT, str(cvae_onnx), str(tmp_path / "emb.npy"),
                           str(tmp_path / "trace.npz")], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    trace = np.load(tmp_path / "trace.npz")
    assert trace["targets"].shape == (250, 27)
    policy = load_policy("cvae")
    policy.reset(None)
    torch_targets = np.stack([policy.act({"proprio": p[None], "text_emb": emb[None]})[0] for p in trace["proprio"]])
    assert np.max(np.abs(torch_targets - trace["targets"])) <= 1e-4
    assert np.ptp(trace["targets"], axis=0).max() > 0.01  # the policy moved: not a constant output compared


def test_rsl_rl_layout_loads_in_on_policy_runner(tmp_path: Path) -> None:
    """OnPolicyRunner.load (built from the stored runner config) reads the file; its mean action is the teacher's."""
    from rsl_rl.runners import OnPolicyRunner
    from tensordict import TensorDict

    out = tmp_path / "teacher_rsl.pt"
    assert main(["export", "--policy", "teacher", "--rsl-rl", str(out)]) == 0
    saved = torch.load(out, weights_only=False)
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter", "infos"} <= set(saved)
    width = int(saved["actor_state_dict"]["mlp.0.weight"].shape[1])  # teacher state + the contract's reference

    class Env:
        num_envs, num_actions, device, cfg, max_episode_length = 1, 27, "cpu", {}, 1
        episode_length_buf = torch.zeros(1, dtype=torch.long)

        def get_observations(self) -> TensorDict:
            return TensorDict({"policy": torch.zeros(1, width)}, batch_size=[1])

    runner = OnPolicyRunner(Env(), json.loads(saved["infos"]["runner_cfg"]), log_dir=None, device="cpu")
    infos = runner.load(str(out))
    assert "critic" in infos["note"]
    obs = torch.randn(4, width)
    with torch.inference_mode():
        got = runner.get_inference_policy()(TensorDict({"policy": obs}, batch_size=[4]))
    module = ex.build_module(*read_checkpoint("teacher"))
    with torch.inference_mode():
        want = module(obs[:, :175], obs[:, 175:])
    assert torch.allclose(got, want, atol=1e-6)


def test_rsl_rl_refuses_a_student(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A distilled student is no actor-critic: one line, exit status 2."""
    assert main(["export", "--policy", "mlp", "--rsl-rl", str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lwbc: error:") and "teacher" in err[0]


@pytest.mark.parametrize("flag,name", [("--onnx", "x.onnx"), ("--rsl-rl", "x.pt"), ("--mjcf", "x.xml")])
def test_unwritable_export_path_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str,
                                            name: str) -> None:
    """A path under a regular file (unwritable even for root) fails before any work: one line, exit 2."""
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert main(["export", "--policy", "teacher", flag, str(blocker / name)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lwbc: error:") and "cannot write" in err[0]


def test_an_export_for_another_contract_is_refused_by_the_loader(cvae_onnx: Path, tmp_path: Path) -> None:
    """An ONNX file is a policy like a checkpoint: its stored contract is checked before it runs."""
    import json

    import onnx

    from lwbc.policies.loading import load_policy
    from lwbc.policies.onnx_runtime import META_PROP

    model = onnx.load(str(cvae_onnx))
    for prop in model.metadata_props:
        if prop.key == META_PROP:
            meta = json.loads(prop.value)
            meta["contract"]["history_steps"] = 10
            prop.value = json.dumps(meta)
    onnx.save(model, str(tmp_path / "h10.onnx"))
    with pytest.raises(LwbcError, match="observation contract does not match this lwbc: history_steps is 10"):
        load_policy(tmp_path / "h10.onnx")
