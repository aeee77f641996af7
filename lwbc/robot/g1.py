"""Build the Unitree G1 MuJoCo model from the project's parameter table with ``mujoco.MjSpec``.

The configuration, the PD-gain rule and the fixed names are in :mod:`lwbc.robot.config` (named
here too); a ``cfg.mjcf`` model is adapted by :mod:`lwbc.robot.external`.
"""
from __future__ import annotations

import mujoco
import numpy as np

from lwbc.robot.config import (
    FLOATING_JOINT, FLOOR_GEOM, FOOT_BODIES, ROOT_BODY, G1Cfg, check_joint_names, home_joint_pos, joint_armature,
    make_g1_cfg, pd_gains,
)
from lwbc.robot.external import build_external_g1_model
from lwbc.robot.g1_table import BODIES, HOME_PELVIS_POS_M, JOINTS
from lwbc.robot.joints import KEYPOINT_NAMES, KEYPOINT_SITES, LOCKED_FOR_27
from lwbc.robot.params import BodyParams
from lwbc.robot.sensors import add_observation_sensors

# Collision filtering: robot geoms collide with the floor only (no self-collision), which keeps
# the contact count, and so the step cost, low and matches the paper's flat-ground task.
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 1
_FLOOR_CONTYPE, _FLOOR_CONAFFINITY = 1, 2
_VISUAL_GROUP, _COLLISION_GROUP = 2, 3
_JOINT_BY_NAME = {j.name: j for j in JOINTS}


def _add_visuals(body: mujoco.MjsBody, child_offsets: list[np.ndarray], name: str) -> None:
    """Capsules from the body origin to each child, plus a few boxes for pelvis, torso, feet."""
    rgba = [0.75, 0.77, 0.8, 1.0]
    dark = [0.25, 0.27, 0.3, 1.0]
    def visual(**kw: object) -> None:
        g = body.add_geom(contype=0, conaffinity=0, group=_VISUAL_GROUP, density=0.0, **kw)
        g.rgba = kw.get("rgba", rgba)  # type: ignore[assignment]
    for offset in child_offsets:
        if np.linalg.norm(offset) > 0.03:
            visual(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.028, 0, 0],
                   fromto=[0, 0, 0, *offset], rgba=rgba)
    if name == "pelvis":
        visual(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.1, 0.05], pos=[0, 0, -0.06], rgba=dark)
    elif name == "torso_link":
        visual(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.07, 0.11, 0.14], pos=[0.0, 0, 0.17], rgba=rgba)
        visual(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.065, 0, 0], pos=[0, 0, 0.43], rgba=dark)
    elif name in FOOT_BODIES:
        visual(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.095, 0.035, 0.012], pos=[0.04, 0, -0.024], rgba=dark)
    elif name.endswith("wrist_yaw_link"):
        visual(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.035, 0, 0], pos=[0.08, 0, 0], rgba=dark)


def _add_world(spec: mujoco.MjSpec, cfg: G1Cfg) -> None:
    """Compiler and solver settings, the checkered floor and the light."""
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.degree = False
    spec.option.timestep = 1.0 / cfg.physics_hz
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = 20
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST

    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                           rgb1=[0.2, 0.3, 0.4], rgb2=[0.1, 0.2, 0.3])
    mat = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.worldbody.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                            material="grid", contype=_FLOOR_CONTYPE, conaffinity=_FLOOR_CONAFFINITY,
                            friction=[1.0, 0.005, 0.0001])
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.8, 0.8, 0.8])


def _add_body(parent: mujoco.MjsBody, b: BodyParams, cfg: G1Cfg, actuated: set[str],
              child_offsets: list[np.ndarray]) -> mujoco.MjsBody:
    """One body of the table under ``parent``: inertia, joint (free, hinge, or none when locked),
    collision geoms, sites and, with ``cfg.visuals``, the visual geoms."""
    body = parent.add_body(name=b.name, pos=list(b.pos), quat=list(b.quat))
    body.explicitinertial = True
    body.mass = b.mass
    body.ipos = list(b.com)
    body.iquat = list(b.inertia_quat)
    body.inertia = list(b.diag_inertia)
    if b.joint is None:
        body.add_freejoint(name=FLOATING_JOINT)
    elif b.joint in actuated:
        jp = _JOINT_BY_NAME[b.joint]
        body.add_joint(name=jp.name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(jp.axis),
                       range=list(jp.range_rad), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                       armature=joint_armature(jp.name))
    for g in b.geoms:
        kw: dict[str, object] = dict(name=g.name, contype=_ROBOT_CONTYPE, conaffinity=_ROBOT_CONAFFINITY,
                                     group=_COLLISION_GROUP, density=0.0, rgba=[0.8, 0.2, 0.2, 0.3])
        if g.kind == "sphere":
            kw.update(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[g.size[0], 0, 0], pos=list(g.pos or (0, 0, 0)))
        else:
            kw.update(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[g.size[0], 0, 0], fromto=list(g.fromto or ()))
        if g.foot:
            kw.update(friction=[cfg.foot_friction, 0.005, 0.0001], condim=3, priority=1)
        body.add_geom(**kw)
    for s in b.sites:
        body.add_site(name=s.name, pos=list(s.pos), size=[0.01, 0, 0], group=4)
    if cfg.visuals:
        _add_visuals(body, child_offsets, b.name)
    return body


def _add_actuators(spec: mujoco.MjSpec, cfg: G1Cfg) -> None:
    """A position actuator (PD gains of :func:`pd_gains`, the joint's effort limit) per actuated joint."""
    for name in cfg.actuated_joints:
        kp, kd = pd_gains(name, cfg)
        jp = _JOINT_BY_NAME[name]
        act = spec.add_actuator(name=name.removesuffix("_joint"), target=name,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kd)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-jp.effort_limit, jp.effort_limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def build_g1_spec(cfg: G1Cfg | None = None) -> mujoco.MjSpec:
    """Build the G1 as an ``MjSpec`` (floor, robot, actuators, keypoint sites, home keyframe).

    The elements are added in the order the model file would list them (world, bodies in tree
    order with their joints and geoms, keypoint sites, camera, actuators, keyframe, sensors)."""
    cfg = cfg or G1Cfg()
    spec = mujoco.MjSpec()
    spec.modelname = f"unitree_g1_{cfg.num_dof}dof"
    _add_world(spec, cfg)

    actuated = set(cfg.actuated_joints)
    children: dict[str, list[np.ndarray]] = {b.name: [] for b in BODIES}
    for b in BODIES:
        if b.parent in children:
            children[b.parent].append(np.array(b.pos))
    bodies: dict[str, mujoco.MjsBody] = {"world": spec.worldbody}
    for b in BODIES:
        bodies[b.name] = _add_body(bodies[b.parent], b, cfg, actuated, children[b.name])

    for keypoint in KEYPOINT_NAMES:
        body_name, pos = KEYPOINT_SITES[keypoint]
        bodies[body_name].add_site(name=f"kp_{keypoint}", pos=list(pos), size=[0.02, 0, 0], group=4,
                                   rgba=[0.1, 0.9, 0.1, 0.6])

    bodies[ROOT_BODY].add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                 pos=[2.2, -2.2, 0.35], xyaxes=[0.707, 0.707, 0, -0.074, 0.074, 0.994])
    _add_actuators(spec, cfg)
    home = home_joint_pos(cfg.actuated_joints)
    spec.add_key(name="home", qpos=[*HOME_PELVIS_POS_M, 1.0, 0.0, 0.0, 0.0, *home], ctrl=list(home))
    add_observation_sensors(spec, cfg)
    return spec


def build_g1_model(cfg: G1Cfg | None = None) -> mujoco.MjModel:
    """Compile the G1 model. Bodies left without a joint (the locked waist links) are fused
    into their parent, so the 27-DoF model has 28 links: the pelvis and one per joint. With
    ``cfg.mjcf`` the external model is loaded and adapted instead (:mod:`lwbc.robot.external`)."""
    if cfg is not None and cfg.mjcf:
        return build_external_g1_model(cfg)
    spec = build_g1_spec(cfg)
    spec.compiler.fusestatic = True
    return spec.compile()


def standing_height_m(model: mujoco.MjModel) -> float:
    """Pelvis height at the home keyframe."""
    return float(model.key_qpos[model.key("home").id][2])


__all__ = [
    "G1Cfg", "make_g1_cfg", "build_g1_spec", "build_g1_model", "pd_gains", "joint_armature",
    "home_joint_pos", "standing_height_m", "check_joint_names", "LOCKED_FOR_27",
    "ROOT_BODY", "FLOATING_JOINT", "FLOOR_GEOM", "FOOT_BODIES",
]
