"""Model summary (``lwbc info``) and validation of external G1 MJCF files."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1 import G1Cfg, check_joint_names, standing_height_m
from lwbc.robot.joints import JOINT_NAMES_29


def load_external_mjcf(path: str | Path, cfg: G1Cfg) -> mujoco.MjModel:
    """Load a G1 MJCF (for example one with meshes) that uses the standard joint names.

    The hinge joints must be exactly the configuration's actuated joints, or, for a 27-DoF
    configuration, the full 29-joint set (the two waist joints are then left passive by the
    caller). Anything else raises one message listing the missing and extra joints.
    """
    path = Path(path)
    if not path.is_file():
        raise LwbcError(f"{path}: MJCF file not found")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as error:  # mujoco raises ValueError with the parser's message
        raise LwbcError(f"{path}: MuJoCo could not load it: {error}") from None
    hinges = [model.joint(i).name for i in range(model.njnt)
              if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    expected = cfg.actuated_joints
    if cfg.num_dof == 27 and sorted(hinges) == sorted(JOINT_NAMES_29):
        return model
    check_joint_names(hinges, expected, str(path))
    return model


def model_summary(model: mujoco.MjModel, cfg: G1Cfg) -> dict:
    """The facts ``lwbc info`` prints, as a JSON-ready dict."""
    actuated = [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)]
    return {
        "model": model.names[: model.names.index(b"\0")].decode() if model.names else "",
        "num_dof": int(model.nv - 6),
        "num_actuated": int(model.nu),
        "actuated_joints": actuated,
        "num_bodies": int(model.nbody - 1),
        "total_mass_kg": round(float(np.sum(model.body_mass)), 4),
        "standing_height_m": round(standing_height_m(model), 4) if model.nkey else None,
        "physics_hz": round(1.0 / float(model.opt.timestep), 6),
        "control_hz": cfg.control_hz,
        # from the model's own timestep: a 500 Hz external model takes 10 physics steps per control step
        "substeps": max(1, int(round(1.0 / (cfg.control_hz * float(model.opt.timestep))))),
        "timestep_s": float(model.opt.timestep),
    }
