"""External G1 models for sim2sim: load an MJCF whose joints match the G1's by name, and write a variant.

:func:`build_external_g1_model` turns any G1 MJCF with the standard joint names into the model
lwbc simulates: its bodies, inertials, collision geometry, joint ranges, armature and timestep
are the file's (that is the point of sim2sim); what the policy and the measurements need is
added the same way :func:`lwbc.robot.g1.build_g1_spec` adds it:

- position actuators in the canonical action order, with the configuration's PD gains (the
  policy's deployment gains) and the file's torque limits where it has actuators, else the table's;
- the keypoint sites, the sole touch sites and the observation sensors, the ``home`` keyframe and
  the ``track`` camera; a floor plane when the file has none.

The file's own actuators, sensors and keyframes are dropped. Joints are matched by name: the
file may declare its bodies in another order (sibling bodies are re-ordered until the joint
coordinates follow the canonical order), and a 29-joint file serves the 27-DoF configuration
with the two waist joints locked at zero. Any other difference (a missing or an extra joint) is
one error listing them. Sole geoms keep the parameter table's names (the randomisation and the
ground placement find them by name).

:func:`lwbc.robot.variant.write_variant_mjcf` writes such a file: lwbc's G1 with other link masses,
friction, collision geometry, physics rate and body / actuator order.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1_table import HOME_JOINT_POS_RAD, HOME_PELVIS_POS_M, JOINTS
from lwbc.robot.joints import JOINT_NAMES_29, KEYPOINT_NAMES, KEYPOINT_SITES, LOCKED_FOR_27

from lwbc.robot.config import G1Cfg, pd_gains
from lwbc.robot.sensors import add_observation_sensors, sole_site_name

_PREFIX = "lwbcreorder_"  # attach needs a prefix (an empty one breaks saving); stripped right after


def mjcf_sha256(path: str | Path) -> str:
    """SHA-256 of the MJCF file's bytes (what a report names the model by)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _load_spec(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise LwbcError(f"{path}: MJCF file not found")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as error:  # mujoco raises ValueError with the parser's message
        raise LwbcError(f"{path}: MuJoCo could not load it: {str(error).strip().splitlines()[0]}") from None


def _check_joints(spec: mujoco.MjSpec, cfg: G1Cfg, source: str) -> None:
    """One error listing missing and extra joints; locks the waist of a 29-joint file for 27 DoF."""
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    hinges = [j.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    others = [j.name for j in spec.joints if j.type not in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_HINGE)]
    expected = list(cfg.actuated_joints)
    if cfg.num_dof == 27 and sorted(hinges) == sorted(JOINT_NAMES_29):
        for name in LOCKED_FOR_27:
            spec.delete(spec.joint(name))
        hinges = [n for n in hinges if n not in LOCKED_FOR_27]
    missing = [n for n in expected if n not in hinges]
    extra = [n for n in hinges + others if n not in expected]
    if missing or extra:
        parts = ([f"missing joints: {', '.join(missing)}"] if missing else []) + (
            [f"extra joints: {', '.join(extra)}"] if extra else [])
        raise LwbcError(f"{source}: the model's joints do not match the policy's {len(expected)}-joint G1 "
                        f"({'; '.join(parts)})")
    if len(free) != 1 or free[0].parent.name != "pelvis":
        raise LwbcError(f"{source}: the model needs one free joint on body 'pelvis' (the floating base)")


def _subtree_key(body: mujoco.MjsBody, order: dict[str, int]) -> float:
    keys = [order[j.name] for j in body.find_all(mujoco.mjtObj.mjOBJ_JOINT) if j.name in order]
    return float(min(keys)) if keys else np.inf


def _reorder(spec: mujoco.MjSpec, order: dict[str, int]) -> None:
    """Re-declare sibling bodies so every subtree's joints come in ``order`` (depth first)."""
    stack = [spec.worldbody]
    while stack:
        parent = stack.pop()
        children = list(parent.bodies)
        ranked = sorted(children, key=lambda b: _subtree_key(b, order))
        if [b.name for b in ranked] != [b.name for b in children]:
            names = [b.name for b in ranked]
            source = spec.copy()  # attaching moves the bodies out of the source: a fresh copy per level
            for asset in list(source.textures) + list(source.materials) + list(source.meshes) + list(source.hfields):
                source.delete(asset)  # the attached bodies refer to the assets still in ``spec`` by name
            for child in children:
                spec.delete(child)
            for name in names:
                parent.add_frame().attach_body(source.body(name), _PREFIX, "")
            for kind in (mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM,
                         mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_CAMERA, mujoco.mjtObj.mjOBJ_LIGHT):
                for element in spec.worldbody.find_all(kind):
                    if element.name.startswith(_PREFIX):
                        element.name = element.name[len(_PREFIX):]
            children = [spec.body(n) for n in names]
        stack.extend(children)


def _effort_limits(spec: mujoco.MjSpec) -> dict[str, float]:
    """Torque limit per joint from the file's actuators (force range), where it has them."""
    out = {}
    for act in spec.actuators:
        lo, hi = act.forcerange
        if act.forcelimited != mujoco.mjtLimited.mjLIMITED_FALSE and hi > lo:
            out[act.target] = float(max(abs(lo), abs(hi)))
    return out


def build_external_g1_spec(cfg: G1Cfg) -> mujoco.MjSpec:
    """The spec of ``cfg.mjcf`` made ready for lwbc (module docstring)."""
    path = Path(cfg.mjcf)
    spec = _load_spec(path)
    _check_joints(spec, cfg, str(path))
    names = [b.name for b in spec.bodies]
    needed = sorted({body for body, _ in KEYPOINT_SITES.values()} | {"left_ankle_roll_link", "right_ankle_roll_link"})
    absent = [b for b in needed if b not in names]
    if absent:
        raise LwbcError(f"{path}: the model lacks the G1 bodies {', '.join(absent)}")
    limits = _effort_limits(spec)
    ours = {f"kp_{k}" for k in KEYPOINT_NAMES} | {sole_site_name(s) for s in ("left", "right")}
    for element in list(spec.actuators) + list(spec.sensors) + list(spec.keys) + [
            s for s in spec.sites if s.name in ours] + [c for c in spec.cameras if c.name == "track"]:
        spec.delete(element)
    order = {n: i for i, n in enumerate(cfg.actuated_joints)}
    hinge_order = [j.name for j in spec.worldbody.find_all(mujoco.mjtObj.mjOBJ_JOINT) if j.name in order]
    if hinge_order != list(cfg.actuated_joints):
        _reorder(spec, order)
    for keypoint in KEYPOINT_NAMES:
        body, pos = KEYPOINT_SITES[keypoint]
        spec.body(body).add_site(name=f"kp_{keypoint}", pos=list(pos), size=[0.02, 0, 0], group=4,
                                 rgba=[0.1, 0.9, 0.1, 0.6])
    spec.body("pelvis").add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[2.2, -2.2, 0.35],
                                   xyaxes=[0.707, 0.707, 0, -0.074, 0.074, 0.994])
    if not any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms):
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                friction=[1.0, 0.005, 0.0001])
    table = {j.name: j for j in JOINTS}
    for name in cfg.actuated_joints:
        kp, kd = pd_gains(name, cfg)
        limit = limits.get(name, table[name].effort_limit)
        act = spec.add_actuator(name=name.removesuffix("_joint"), target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kd)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-limit, limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    home = [HOME_JOINT_POS_RAD.get(n, 0.0) for n in cfg.actuated_joints]
    spec.add_key(name="home", qpos=[*HOME_PELVIS_POS_M, 1.0, 0.0, 0.0, 0.0, *home], ctrl=home)
    add_observation_sensors(spec, cfg)
    return spec


def build_external_g1_model(cfg: G1Cfg) -> mujoco.MjModel:
    """Compile :func:`build_external_g1_spec` (static bodies fused, as the built-in model is)."""
    spec = build_external_g1_spec(cfg)
    spec.compiler.fusestatic = True
    try:
        model = spec.compile()
    except Exception as error:  # compile errors are ValueErrors with MuJoCo's message
        raise LwbcError(f"{cfg.mjcf}: the adapted model does not compile: {str(error).strip().splitlines()[0]}") from None
    got = [model.joint(i).name for i in range(1, model.njnt)]
    if got != list(cfg.actuated_joints):
        raise LwbcError(f"{cfg.mjcf}: joint coordinates come in an order no re-ordering of sibling bodies fixes: "
                        f"{', '.join(got)}")
    ratio = 1.0 / (cfg.control_hz * model.opt.timestep)
    if abs(ratio - round(ratio)) > 1e-6:
        raise LwbcError(f"{cfg.mjcf}: timestep {model.opt.timestep} s does not divide the {cfg.control_hz:g} Hz "
                        "control period")
    return model


__all__ = ["mjcf_sha256", "build_external_g1_spec", "build_external_g1_model"]
