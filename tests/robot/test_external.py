"""External G1 models (sim2sim): the variant lwbc writes, loading by joint name, the joint-mismatch error."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lwbc.errors import LwbcError
from lwbc.robot.external import mjcf_sha256
from lwbc.robot.variant import write_variant_mjcf
from lwbc.robot.g1 import build_g1_model, make_g1_cfg
from lwbc.robot.joints import JOINT_NAMES_27
from lwbc.sim.batch import BatchedSim
from lwbc.sim.stepper import make_sim_cfg


@pytest.fixture(scope="module")
def variant(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sim2sim variant written by lwbc."""
    path = tmp_path_factory.mktemp("variant") / "variant.xml"
    write_variant_mjcf(path, seed=0)
    return path


def test_variant_differs_in_mass_friction_geometry_rate_and_order(variant: Path) -> None:
    """The variant is really another model: masses, sole friction, collision sizes, timestep and declaration order."""
    raw = mujoco.MjModel.from_xml_path(str(variant))
    base = build_g1_model()
    common = [base.body(i).name for i in range(1, base.nbody)]
    ratio = np.array([raw.body(n).mass[0] / base.body(n).mass[0] for n in common])
    assert ratio.min() < 0.95 and ratio.max() > 1.05
    feet = [i for i in range(raw.ngeom) if raw.geom_priority[i] > 0]
    assert feet and np.allclose(raw.geom_friction[feet, 0], 0.9)
    collision = [i for i in range(raw.ngeom) if raw.geom_contype[i] and raw.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE]
    base_collision = [i for i in range(base.ngeom) if base.geom_contype[i] and base.geom_type[i] != 0]
    assert raw.geom_size[collision, 0].sum() > 1.1 * base.geom_size[base_collision, 0].sum()
    assert raw.opt.timestep == pytest.approx(0.004)
    text = variant.read_text()
    assert text.index('name="right_hip_pitch_joint"') < text.index('name="left_hip_pitch_joint"')
    hinges = [raw.joint(i).name for i in range(1, raw.njnt)]
    assert hinges != list(JOINT_NAMES_27) and sorted(hinges) == sorted(JOINT_NAMES_27)


def test_variant_loads_in_canonical_order_with_policy_gains(variant: Path) -> None:
    """Joints matched by name come out in action order; actuators get the configured gains; physics stays the file's."""
    model = build_g1_model(make_g1_cfg(mjcf=str(variant), leg_natural_freq_hz=10.0))
    assert [model.joint(i).name for i in range(1, model.njnt)] == list(JOINT_NAMES_27)
    assert [model.joint(int(model.actuator_trnid[i, 0])).name for i in range(model.nu)] == list(JOINT_NAMES_27)
    own = build_g1_model(make_g1_cfg(leg_natural_freq_hz=10.0))
    assert np.allclose(model.actuator_gainprm[:, 0], own.actuator_gainprm[:, 0])
    raw = mujoco.MjModel.from_xml_path(str(variant))
    assert float(model.body_mass.sum()) == pytest.approx(float(raw.body_mass.sum()))
    assert model.nkey == 1 and model.key("home") is not None


def test_simulator_steps_the_variant_at_its_rate(variant: Path) -> None:
    """BatchedSim built from the file takes 5 physics steps of 4 ms per 50 Hz control step, and stands."""
    sim = BatchedSim(make_sim_cfg(2, mjcf=str(variant)))
    try:
        assert sim.substeps == 5 and sim.dt_s == pytest.approx(0.02)
        for _ in range(50):
            sim.step(np.tile(sim.home_joint_pos, (2, 1)))
        assert np.all(sim.base_pos_w[:, 2] > 0.6) and sim.failures_total == 0
    finally:
        sim.close()


def _broken(variant: Path, tmp_path: Path) -> Path:
    text = variant.read_text().replace('name="left_knee_joint"', 'name="left_knee_joint_renamed"')
    text = re.sub(r'<joint name="right_wrist_yaw_joint"[^>]*/>', "", text)
    out = tmp_path / "broken.xml"
    out.write_text(text)
    return out


def test_joint_mismatch_lists_missing_and_extra(variant: Path, tmp_path: Path) -> None:
    """A renamed and a removed joint: one message naming both missing joints and the extra one."""
    with pytest.raises(LwbcError) as err:
        build_g1_model(make_g1_cfg(mjcf=str(_broken(variant, tmp_path))))
    message = str(err.value)
    assert "missing joints: left_knee_joint, right_wrist_yaw_joint" in message
    assert "extra joints: left_knee_joint_renamed" in message and "\n" not in message


def test_eval_mjcf_mismatch_is_one_line_exit_2(variant: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`lwbc eval --mjcf` with a mismatching model stops before any episode: one line, exit status 2."""
    from lwbc.cli import main

    code = main(["eval", "smoke", "--policy", "test:stand", "--mjcf", str(_broken(variant, tmp_path)),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("lwbc: error:") and "missing joints" in err[0]
    assert not (tmp_path / "out" / "metrics.csv").exists()


def test_missing_mjcf_is_one_error(tmp_path: Path) -> None:
    """A path that does not exist names itself."""
    with pytest.raises(LwbcError, match="MJCF file not found"):
        build_g1_model(make_g1_cfg(mjcf=str(tmp_path / "nope.xml")))


def test_sha256_is_of_the_file_bytes(variant: Path) -> None:
    """Reports name the model by this hash: it changes with one byte of the file."""
    import hashlib

    assert mjcf_sha256(variant) == hashlib.sha256(variant.read_bytes()).hexdigest()
