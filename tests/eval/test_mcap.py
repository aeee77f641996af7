"""MCAP rollout recording: schemas, Foxglove /tf, metadata, simulated time, compression, plan runs."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from lwbc.errors import LwbcError
from lwbc.eval.mcap_format import ROLLOUT_FORMAT_VERSION, SCHEMAS, make_rollout_metadata
from lwbc.eval.mcap_log import RolloutWriter, make_mcap_log_cfg
from lwbc.eval.plan import parse_plan
from lwbc.eval.rollout import count_falls, is_fallen, run_plan
from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
from lwbc.policies.loading import load_policy
from lwbc.policies.students import make_student, make_student_cfg
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES
from lwbc.text.encoders import make_text_encoder

TEXT_DIM = 32
# 0.54 s: the switch falls between two 10 Hz text ticks (steps 25 and 30 of 50 Hz control)
PLAN = "walk forward: 0.54\nwave the right hand: 0.46\n"


def random_student(path: Path) -> Path:
    """A randomly initialised compact CVAE with the hashing encoder, saved as a checkpoint."""
    torch.manual_seed(0)
    cfg = make_student_cfg("cvae", "compact", text_dim=TEXT_DIM)
    meta = make_meta("cvae", cfg.to_dict(), make_contract(), make_text_encoder("hashing", dim=TEXT_DIM))
    return save_checkpoint(path, make_student(cfg), meta)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """One 1 s plan run (two commands), recorded once for the tests below."""
    root = tmp_path_factory.mktemp("mcap")
    ckpt = random_student(root / "student.pt")
    out = root / "run.mcap"
    result = run_plan(load_policy(ckpt), parse_plan(PLAN, "plan.txt"), out, seed=3, checkpoint=ckpt)
    return SimpleNamespace(ckpt=ckpt, out=out, result=result)


def messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """topic -> [(log_time_ns, decoded JSON)] through mcap's own indexed reader."""
    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def test_every_json_channel_has_a_jsonschema_the_messages_satisfy(recorded: SimpleNamespace) -> None:
    """Foxglove decodes JSON channels through their JSON schema: every message must validate (the protobuf
    channels carry Foxglove's own schemas: tests/eval/test_foxglove_mcap.py)."""
    jsonschema = pytest.importorskip("jsonschema")
    with open(recorded.out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        json_schemas = set()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert (channel.message_encoding, schema.encoding) in {("json", "jsonschema"), ("protobuf", "protobuf")}
            if channel.message_encoding == "json":
                assert json.loads(schema.data) == SCHEMAS[schema.name]
                json_schemas.add(schema.id)
        assert len(json_schemas) >= 8
        validators = {sid: jsonschema.Draft202012Validator(json.loads(summary.schemas[sid].data)) for sid in json_schemas}
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                validators[schema.id].validate(json.loads(message.data))


def test_tf_chain_reproduces_mujoco_link_poses(recorded: SimpleNamespace) -> None:
    """/tf is parent-relative; composing it from 'world' must give MuJoCo's world pose of every link."""
    msgs = messages(recorded.out)
    model = build_g1_model(make_g1_cfg(27))
    data = mujoco.MjData(model)
    step = 17
    base = msgs["/base_pose"][step][1]["pose"]
    data.qpos[:3] = [base["position"][k] for k in "xyz"]
    data.qpos[3:7] = [base["orientation"][k] for k in "wxyz"]
    data.qpos[7:] = msgs["/joint_state"][step][1]["position_rad"]
    mujoco.mj_kinematics(model, data)
    world = {"world": (np.zeros(3), np.eye(3))}
    for tf in msgs["/tf"][step][1]["transforms"]:  # parents come before children
        pos_p, rot_p = world[tf["parent_frame_id"]]
        q = tf["rotation"]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([q["w"], q["x"], q["y"], q["z"]]))
        t = np.array([tf["translation"][k] for k in "xyz"])
        world[tf["child_frame_id"]] = (pos_p + rot_p @ t, rot_p @ rot.reshape(3, 3))
    for name in ("pelvis", "left_wrist_yaw_link", "right_ankle_roll_link"):
        np.testing.assert_allclose(world[name][0], data.body(name).xpos, atol=1e-9)
        np.testing.assert_allclose(world[name][1], data.body(name).xmat.reshape(3, 3), atol=1e-9)


def test_metadata_identifies_checkpoint_seed_and_versions(recorded: SimpleNamespace) -> None:
    """A rollout must say exactly which weights, seed and software produced it."""
    with open(recorded.out, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    head = meta["lwbc"]
    assert head["format_version"] == str(ROLLOUT_FORMAT_VERSION)
    assert head["checkpoint_sha256"] == hashlib.sha256(recorded.ckpt.read_bytes()).hexdigest()
    assert head["seed"] == "3" and head["suite"] == "plan" and head["text_encoder"] == f"hashing:{TEXT_DIM}"
    assert head["mujoco_version"] == mujoco.__version__ and "lwbc_version" in head
    assert json.loads(meta["robot"]["joint_names"]) == list(JOINT_NAMES_27)
    assert [c["text"] for c in json.loads(meta["plan"]["commands"])] == ["walk forward", "wave the right hand"]
    assert json.loads(meta["summary"]["falls"]) == recorded.result.summary["falls"]


def test_log_times_are_simulated_control_steps(recorded: SimpleNamespace) -> None:
    """Foxglove plays a rollout at its simulated pace: stamps are k * 20 ms from zero."""
    stamps = [t for t, _ in messages(recorded.out)["/joint_state"]]
    assert stamps == [k * 20_000_000 for k in range(50)]
    first = messages(recorded.out)["/action"][3][1]["timestamp"]
    assert first == {"sec": 0, "nsec": 60_000_000}


def test_commands_switch_at_plan_times_and_reach_the_policy_at_the_next_text_tick(recorded: SimpleNamespace) -> None:
    """The text encoder runs at 10 Hz: a switch at 0.54 s is logged at once but embedded from 0.60 s."""
    cmds = [m for _, m in messages(recorded.out)["/command"]]
    assert [c["index"] for c in cmds].index(1) == 27
    assert [c["embedding_index"] for c in cmds].index(1) == 30
    assert cmds[27]["text"] == "wave the right hand" and cmds[27]["start_s"] == pytest.approx(0.54)


def test_cvae_latent_is_recorded_every_step(recorded: SimpleNamespace) -> None:
    """Latent analyses read the CVAE's mu per step from the rollout."""
    latent = np.array([m["values"] for _, m in messages(recorded.out)["/latent"]])
    assert latent.shape == (50, 128) and np.isfinite(latent).all()
    assert not np.allclose(latent[0], latent[-1])


def test_chunks_are_zstd_compressed(recorded: SimpleNamespace) -> None:
    """Compression keeps a 50 Hz recording with /tf small enough to keep beside every suite run."""
    with open(recorded.out, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and {c.compression for c in chunks} == {"zstd"}
    assert sum(len(c.data) for c in chunks) < 0.5 * sum(c.uncompressed_size for c in chunks)


def test_chunks_are_flushed_every_flush_interval(tmp_path: Path) -> None:
    """Periodic flushes bound what a killed run loses, whatever the chunk size."""
    model = build_g1_model(make_g1_cfg(27))
    home = model.key("home").qpos
    with RolloutWriter(tmp_path / "f.mcap", model, make_rollout_metadata(suite="unit", seed=0), JOINT_NAMES_27,
                       0.02, cfg=make_mcap_log_cfg(flush_every_s=0.05, log_tf=False)) as writer:
        for k in range(10):
            writer.log_step(0.02 * k, home, np.zeros(model.nv), home[7:],
                            {"text": "stand", "index": 0, "start_s": 0.0, "duration_s": 0.2})
    with open(tmp_path / "f.mcap", "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    # the head (robot geometry at t = 0) is flushed at once; then after the steps at 0.06, 0.12 and 0.18 s
    assert [c.message_end_time for c in chunks] == [0, 60_000_000, 120_000_000, 180_000_000]


def test_same_seed_gives_identical_recordings(tmp_path: Path, recorded: SimpleNamespace) -> None:
    """A rollout is reproducible from its metadata: same checkpoint and seed, same messages."""
    again = tmp_path / "again.mcap"
    run_plan(load_policy(recorded.ckpt), parse_plan(PLAN, "plan.txt"), again, seed=3, checkpoint=recorded.ckpt)
    assert messages(again) == messages(recorded.out)


def test_writer_records_reference_keypoints_with_lz4(tmp_path: Path) -> None:
    """Suites that track a reference log it beside the robot; lz4 is the fallback compression."""
    model = build_g1_model(make_g1_cfg(27))
    meta = make_rollout_metadata(suite="unit", seed=0)
    ref = np.arange(21, dtype=float).reshape(7, 3)
    with RolloutWriter(tmp_path / "ref.mcap", model, meta, JOINT_NAMES_27, 0.02,
                       cfg=make_mcap_log_cfg("lz4", log_tf=False)) as writer:
        for k in range(3):
            writer.log_step(0.02 * k, model.key("home").qpos, np.zeros(model.nv), model.key("home").qpos[7:],
                            {"text": "stand", "index": 0, "start_s": 0.0, "duration_s": 0.06},
                            reference_keypoint_pos_w=ref + k)
    msgs = messages(tmp_path / "ref.mcap")
    assert "/tf" not in msgs and "/latent" not in msgs
    last = msgs["/reference/keypoints"][2][1]
    assert last["name"] == list(KEYPOINT_NAMES)
    assert [p["x"] for p in last["positions"]] == (ref[:, 0] + 2).tolist()


def test_writer_rejects_wrong_state_sizes(tmp_path: Path) -> None:
    """A caller mixing up qpos and joint angles gets told the expected shapes."""
    model = build_g1_model(make_g1_cfg(27))
    with RolloutWriter(tmp_path / "bad.mcap", model, make_rollout_metadata(suite="unit", seed=0),
                       JOINT_NAMES_27, 0.02) as writer:
        with pytest.raises(LwbcError, match=r"expected qpos \(34,\)"):
            writer.log_step(0.0, np.zeros(27), np.zeros(33), np.zeros(27),
                            {"text": "x", "index": 0, "start_s": 0.0, "duration_s": 1.0})


def test_unknown_compression_lists_choices() -> None:
    """A typo in the compression name names the valid ones."""
    with pytest.raises(LwbcError, match="zstd, lz4, none"):
        make_mcap_log_cfg("gzip")


def test_teacher_policy_is_refused() -> None:
    """`lwbc run` follows text; a teacher has no text input and needs a reference motion."""
    with pytest.raises(LwbcError, match="teacher"):
        run_plan(SimpleNamespace(kind="teacher"), parse_plan("walk: 1"), None)  # type: ignore[arg-type]


def test_fall_flags_use_height_and_tilt_thresholds() -> None:
    """Upright at 0.75 m is fine; low pelvis or a 90-degree tilt counts as fallen."""
    pos = np.array([[0, 0, 0.75], [0, 0, 0.2], [0, 0, 0.75]])
    s = np.sqrt(0.5)
    quat = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [s, s, 0, 0]])
    assert is_fallen(pos, quat).tolist() == [False, True, True]


def test_falls_count_upright_to_fallen_transitions() -> None:
    """Lying still is one fall; getting up and falling again is a second."""
    assert count_falls(np.array([False, True, True, False, True])) == 2
    assert count_falls(np.array([True, True])) == 1 and count_falls(np.zeros(4, bool)) == 0


def test_plan_run_summary_counts_steps_per_command(recorded: SimpleNamespace) -> None:
    """The summary printed by `lwbc run` splits the run by command at the plan times."""
    s = recorded.result.summary
    assert s["steps"] == 50 and s["duration_s"] == pytest.approx(1.0)
    assert [c["steps"] for c in s["commands"]] == [27, 23]
    assert s["falls"] == count_falls(np.array([m["fallen"] for _, m in messages(recorded.out)["/status"]]))
