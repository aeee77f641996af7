"""`lwbc run` reports per plan line the family, the behaviour signature and command fidelity."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from clipfactory import make_clip

from lwbc.errors import LwbcError
from lwbc.eval.plan import parse_plan
from lwbc.eval.rollout import run_plan
from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.policies.students import make_student, make_student_cfg
from lwbc.text.encoders import make_text_encoder


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    """A random compact CVAE (hashing encoder) and a library with a standing and a 1 m/s walking clip."""
    torch.manual_seed(0)
    cfg = make_student_cfg("cvae", "compact", text_dim=32)
    meta = make_meta("cvae", cfg.to_dict(), make_contract(), make_text_encoder("hashing", dim=32))
    ckpt = save_checkpoint(tmp_path_factory.mktemp("run") / "student.pt", make_student(cfg), meta)
    clips = [make_clip("stand_still", "easy", 2.0, 0.0, 0.0), make_clip("walk_forward", "easy", 2.0, 0.0, 0.0, 1.0)]
    return load_policy(ckpt), clips


def test_every_plan_line_gets_family_signature_and_fidelity(setup: tuple) -> None:
    """A [family] prefix is used as given, a caption gives its clip's family; a random student does not walk."""
    policy, clips = setup
    plan = parse_plan("[walk_forward] go to the door: 1.0\nstand still: 0.6\n")
    summary = run_plan(policy, plan, None, seed=0, randomize=False, reference_clips=clips).summary
    walk, stand = summary["commands"]
    assert (walk["family"], walk["family_source"]) == ("walk_forward", "given")
    assert (stand["family"], stand["family_source"], stand["family_caption"]) == ("stand_still", "caption",
                                                                                  "stand still")
    assert walk["signature"]["duration_s"] == pytest.approx(0.98) and "yaw_change_deg" in walk["signature"]
    assert walk["fidelity_passed"] is False and 0.0 <= walk["command_fidelity"] < 1.0
    assert walk["reference_clip"] == "walk_forward"
    assert {c["name"] for c in walk["checks"]} == {"upright", "travel_direction", "travel_distance", "yaw_change",
                                                   "stepping"}
    assert summary["command_fidelity"] == pytest.approx((walk["command_fidelity"] + stand["command_fidelity"]) / 2)
    json.dumps(summary, allow_nan=False)  # --json prints it as one strict JSON object


def test_unknown_plan_family_fails_before_simulating(setup: tuple) -> None:
    """A misspelt [family] names the plan line and the valid families."""
    policy, clips = setup
    with pytest.raises(LwbcError, match=r"plan\.txt:2: unknown command family 'walk_forwrd'"):
        run_plan(policy, parse_plan("wave: 0.2\n[walk_forwrd] go: 0.2\n", "plan.txt"), None, reference_clips=clips)


def test_fidelity_can_be_left_out(setup: tuple, tmp_path: Path) -> None:
    """fidelity=False gives the old summary (no family keys, no library needed)."""
    policy, _ = setup
    summary = run_plan(policy, parse_plan("go: 0.2\n"), None, fidelity=False).summary
    assert "family" not in summary["commands"][0] and "command_fidelity" not in summary


@pytest.mark.parametrize("leg_hz", [10.0, 30.0])
def test_run_simulates_the_robot_of_the_students_contract(leg_hz: float, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """`lwbc run` steps the robot the student was trained on: a 10 Hz student on the simulator's
    default 30 Hz legs falls within a second, so the plan's world takes the contract's PD gains."""
    import lwbc.eval.rollout as rollout
    from lwbc.robot.config import make_g1_cfg, pd_gains

    cfg = make_student_cfg("cvae", "compact", text_dim=32)
    meta = make_meta("cvae", cfg.to_dict(), make_contract(leg_natural_freq_hz=leg_hz),
                     make_text_encoder("hashing", dim=32))
    policy = load_policy(save_checkpoint(tmp_path / "student.pt", make_student(cfg), meta))
    built: list = []

    class RecordingSim(rollout.BatchedSim):
        def __init__(self, sim_cfg: object) -> None:
            super().__init__(sim_cfg)
            built.append(self)

    monkeypatch.setattr(rollout, "BatchedSim", RecordingSim)
    run_plan(policy, parse_plan("go: 0.1\n"), None, randomize=False, fidelity=False)
    (sim,) = built
    knee = sim.base_model.actuator("left_knee").id
    expected_kp = pd_gains("left_knee_joint", make_g1_cfg(leg_natural_freq_hz=leg_hz))[0]
    assert sim.base_model.actuator_gainprm[knee, 0] == pytest.approx(expected_kp)
