"""An MCAP from `lwbc run` read back: Foxglove scene, reference ghost, command log and joint channels; old files."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from lwbc.cli import main
from lwbc.eval.foxglove import PROTOBUF_CLASSES, read_channels, read_proto
from lwbc.eval.mcap_format import TOPICS
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27

from test_mcap import random_student  # noqa: E402  (tests/eval is on the path through pytest's rootdir)

PLAN = "walk forward: 0.4\nwave the right hand: 0.3\n"
V1_FILE = Path(__file__).parent / "data" / "rollout_v1.mcap"


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """`lwbc run` on a small random student, recorded once."""
    root = tmp_path_factory.mktemp("fox")
    ckpt = random_student(root / "student.pt")
    plan = root / "plan.txt"
    plan.write_text(PLAN)
    out = root / "run.mcap"
    assert main(["run", "--policy", str(ckpt), str(plan), "--out", str(out), "--seed", "1"]) == 0
    return SimpleNamespace(path=out, channels=read_channels(out))


def _json(path: Path, topic: str) -> list[tuple[int, dict]]:
    with open(path, "rb") as f:
        return [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def _class_from_schema(files: list, name: str) -> type:
    """The message class a generic reader builds from the file's own FileDescriptorSet."""
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for fd in files:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def test_every_channel_has_its_documented_schema(run_file: SimpleNamespace) -> None:
    """Each topic carries the schema the table names; foxglove.* ones as protobuf with Foxglove's descriptors."""
    want = {"/robot/geometry", "/reference/geometry", "/reference/tf", "/reference/markers", "/log", "/joints",
            "/joints/target", "/tf", "/joint_state", "/action", "/command", "/status", "/base_pose"}
    assert want <= set(run_file.channels)
    with open(run_file.path, "rb") as f:
        summary = make_reader(f).get_summary()
    decoders: dict[int, type] = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert schema.name == TOPICS[channel.topic]
        if schema.name in PROTOBUF_CLASSES:
            assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
            files = FileDescriptorSet.FromString(schema.data).file
            assert PROTOBUF_CLASSES[schema.name].DESCRIPTOR.file.name in {f.name for f in files}
            decoders[channel.id] = _class_from_schema(files, schema.name)  # as a reader without the package does
        else:
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    with open(run_file.path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.id in decoders:
                assert decoders[channel.id].FromString(message.data).ByteSize() > 0


def test_geometry_entities_follow_tf_frames(run_file: SimpleNamespace) -> None:
    """Every robot entity is frame-locked to a frame /tf publishes; every body with visual geoms has one."""
    (t0, scene), = read_proto(run_file.path, "/robot/geometry")
    tf_frames = {tf["child_frame_id"] for tf in _json(run_file.path, "/tf")[0][1]["transforms"]}
    ids = [e.frame_id for e in scene.entities]
    assert t0 == 0 and set(ids) <= tf_frames and all(e.frame_locked for e in scene.entities)
    model = build_g1_model(make_g1_cfg())
    visual = {model.body(int(model.geom_bodyid[g])).name for g in range(model.ngeom)
              if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 and model.geom_bodyid[g] > 0
              and model.geom_group[g] == 2}
    assert visual == set(ids)
    assert any(len(e.cubes) and len(e.spheres) for e in scene.entities)  # torso box and head sphere
    capsules = sum(len(e.cylinders) for e in scene.entities)
    assert capsules > 10 and sum(len(e.spheres) for e in scene.entities) >= 2 * capsules  # capsule = cylinder + 2 caps


def test_reference_ghost_is_on_its_own_frames_and_starts_at_the_robot(run_file: SimpleNamespace) -> None:
    """The ghost's entities sit on reference/<body> frames of /reference/tf, anchored at the robot's pelvis."""
    (_, ghost), = read_proto(run_file.path, "/reference/geometry")
    ref_tf = _json(run_file.path, "/reference/tf")
    frames = {tf["child_frame_id"] for tf in ref_tf[0][1]["transforms"]}
    assert {e.frame_id for e in ghost.entities} <= frames and all(f.startswith("reference/") for f in frames)
    assert all(c.color.a < 1 for e in ghost.entities for c in e.cylinders)
    pelvis_ref = next(tf for tf in ref_tf[0][1]["transforms"] if tf["child_frame_id"] == "reference/pelvis")
    base = _json(run_file.path, "/base_pose")[0][1]["pose"]["position"]
    assert pelvis_ref["translation"]["x"] == pytest.approx(base["x"], abs=1e-9)
    assert pelvis_ref["translation"]["y"] == pytest.approx(base["y"], abs=1e-9)
    markers = read_proto(run_file.path, "/reference/markers")
    assert len(markers) == run_file.channels["/joints"]["messages"] and len(markers[0][1].entities[0].spheres) == 7


def test_command_log_names_each_command_at_its_start(run_file: SimpleNamespace) -> None:
    """One log line per plan command, stamped at the command's start, plus the episode end."""
    lines = [(t, m.message) for t, m in read_proto(run_file.path, "/log")]
    starts = [(t, text) for t, text in lines if text.startswith("command")]
    assert [t for t, _ in starts] == [0, 400_000_000]
    assert "walk forward" in starts[0][1] and "wave the right hand" in starts[1][1]
    assert lines[-1][1].startswith("episode end")


def test_joint_channels_match_the_lwbc_channels(run_file: SimpleNamespace) -> None:
    """/joints repeats /joint_state with torques inside the effort limits; /joints/target repeats /action."""
    joints = read_proto(run_file.path, "/joints")
    targets = read_proto(run_file.path, "/joints/target")
    state = _json(run_file.path, "/joint_state")
    action = _json(run_file.path, "/action")
    assert [j.name for j in joints[0][1].joints] == list(JOINT_NAMES_27)
    k = 7
    assert np.allclose([j.position for j in joints[k][1].joints], state[k][1]["position_rad"])
    assert np.allclose([j.velocity for j in joints[k][1].joints], state[k][1]["velocity_rad_per_s"])
    assert np.allclose([j.position for j in targets[k][1].joints], action[k][1]["target_rad"])
    effort = np.array([[j.effort for j in m.joints] for _, m in joints])
    model = build_g1_model(make_g1_cfg())
    assert np.abs(effort).max() > 0.1 and np.all(np.abs(effort) <= model.actuator_forcerange[:, 1] + 1e-9)


def test_version_1_files_still_replay() -> None:
    """A file written by the previous format (no Foxglove scene, joints or log) is still read and summarised."""
    from lwbc.analysis.replay import summarize_rollout
    from lwbc.eval.recording import read_rollout

    rollout = read_rollout(V1_FILE)
    assert rollout.records["lwbc"]["format_version"] == "1" and rollout.qpos.shape == (10, 34)
    assert rollout.reference_qpos is None and rollout.reference_keypoint_pos_w is not None
    assert summarize_rollout(rollout)["steps"] == 10
    assert "/robot/geometry" not in read_channels(V1_FILE)
