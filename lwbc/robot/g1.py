"""Build the Unitree G1 MuJoCo model from the project's parameter table with ``mujoco.MjSpec``.

PD gains follow the reflected-inertia rule: each joint is treated as a second-order system
whose inertia is its motor's reflected inertia (the joint armature), tuned to a natural
frequency f and damping ratio zeta:

    kp = armature * omega^2,   kd = 2 * zeta * armature * omega,   omega = 2 pi f.

Upper-body joints use f = 10 Hz (kp = 40 N m/rad on waist yaw, 14.3 on shoulders and elbows,
16.8 on the 4010 wrists). Leg joints use f = 30 Hz (kp = 362 on hip pitch/yaw, 892 on hip roll
and knee, 257 on the ankles): measured on this model, legs tuned below about 27 Hz cannot hold
the crouched home pose against gravity without a balance controller (the robot slowly pitches
forward and falls within 5 s), while 30 Hz stands. zeta = 2 everywhere. The actuator force is
clipped at each joint's effort limit, so the stiffer legs never exceed the motors' torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1_table import BODIES, HOME_JOINT_POS_RAD, HOME_PELVIS_POS_M, JOINTS, MOTORS
from lwbc.robot.joints import (
    JOINT_NAMES_27, JOINT_NAMES_29, KEYPOINT_NAMES, KEYPOINT_SITES, LEG_JOINTS, LOCKED_FOR_27,
)

ROOT_BODY = "pelvis"
FLOATING_JOINT = "floating_base_joint"
FLOOR_GEOM = "floor"
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")

# Collision filtering: robot geoms collide with the floor only (no self-collision), which keeps
# the contact count, and so the step cost, low and matches the paper's flat-ground task.
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 1
_FLOOR_CONTYPE, _FLOOR_CONAFFINITY = 1, 2
_VISUAL_GROUP, _COLLISION_GROUP = 2, 3


@dataclass(frozen=True)
class G1Cfg:
    """How to build the G1 model."""

    num_dof: int = 27
    """27 (the paper: waist roll and pitch locked) or 29 (all joints actuated)."""
    physics_hz: float = 200.0
    """Physics rate; the timestep is its inverse."""
    control_hz: float = 50.0
    """Policy rate; must divide ``physics_hz``."""
    pd_natural_freq_hz: float = 10.0
    """Target natural frequency of the upper-body joints' PD loops (waist, arms)."""
    leg_natural_freq_hz: float = 30.0
    """Target natural frequency of the leg joints' PD loops (hips, knees, ankles)."""
    pd_damping_ratio: float = 2.0
    """Target damping ratio of each joint's PD loop."""
    foot_friction: float = 0.6
    """Nominal sliding friction of the sole capsules (randomised per world by the simulator)."""
    solver_iterations: int = 10
    """Constraint solver iterations per step (Newton converges in a few on this model)."""
    visuals: bool = True
    """Add the visual capsules and boxes that make a render look like a humanoid."""
    mjcf: str = ""
    """An external G1 MJCF to simulate instead of the parameter table's model (sim2sim; its own
    masses, geometry and timestep, this configuration's PD gains: :mod:`lwbc.robot.external`)."""

    def __post_init__(self) -> None:
        if self.num_dof not in (27, 29):
            raise LwbcError(f"num_dof must be 27 or 29, got {self.num_dof}")
        ratio = self.physics_hz / self.control_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise LwbcError(
                f"physics_hz ({self.physics_hz}) must be a whole multiple of control_hz ({self.control_hz})"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.physics_hz / self.control_hz))

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """Actuated joint names in canonical order."""
        return JOINT_NAMES_27 if self.num_dof == 27 else JOINT_NAMES_29


def make_g1_cfg(num_dof: int = 27, **overrides: object) -> G1Cfg:
    """Return the default G1 configuration, optionally with fields replaced."""
    return G1Cfg(num_dof=num_dof, **overrides)  # type: ignore[arg-type]


def joint_armature(joint_name: str) -> float:
    """Joint armature: the motor's reflected inertia times the number of motors driving the joint."""
    joint = next(j for j in JOINTS if j.name == joint_name)
    return MOTORS[joint.motor].reflected_inertia * joint.motors_in_parallel


def pd_gains(joint_name: str, cfg: G1Cfg) -> tuple[float, float]:
    """(kp, kd) of a joint from its armature and the configured natural frequency / damping."""
    freq_hz = cfg.leg_natural_freq_hz if joint_name in LEG_JOINTS else cfg.pd_natural_freq_hz
    omega = 2.0 * np.pi * freq_hz
    armature = joint_armature(joint_name)
    return armature * omega**2, 2.0 * cfg.pd_damping_ratio * armature * omega


def home_joint_pos(names: tuple[str, ...]) -> np.ndarray:
    """Home (slightly crouched standing) joint angles for the given joints."""
    return np.array([HOME_JOINT_POS_RAD.get(n, 0.0) for n in names])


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


def build_g1_spec(cfg: G1Cfg | None = None) -> mujoco.MjSpec:
    """Build the G1 as an ``MjSpec`` (floor, robot, actuators, keypoint sites, home keyframe)."""
    cfg = cfg or G1Cfg()
    spec = mujoco.MjSpec()
    spec.modelname = f"unitree_g1_{cfg.num_dof}dof"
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

    actuated = set(cfg.actuated_joints)
    joint_by_name = {j.name: j for j in JOINTS}
    children: dict[str, list[np.ndarray]] = {b.name: [] for b in BODIES}
    for b in BODIES:
        if b.parent in children:
            children[b.parent].append(np.array(b.pos))

    bodies: dict[str, mujoco.MjsBody] = {"world": spec.worldbody}
    for b in BODIES:
        body = bodies[b.parent].add_body(name=b.name, pos=list(b.pos), quat=list(b.quat))
        body.explicitinertial = True
        body.mass = b.mass
        body.ipos = list(b.com)
        body.iquat = list(b.inertia_quat)
        body.inertia = list(b.diag_inertia)
        bodies[b.name] = body
        if b.joint is None:
            body.add_freejoint(name=FLOATING_JOINT)
        elif b.joint in actuated:
            jp = joint_by_name[b.joint]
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
            _add_visuals(body, children[b.name], b.name)

    for kp in KEYPOINT_NAMES:
        body_name, pos = KEYPOINT_SITES[kp]
        bodies[body_name].add_site(name=f"kp_{kp}", pos=list(pos), size=[0.02, 0, 0], group=4,
                                   rgba=[0.1, 0.9, 0.1, 0.6])

    bodies[ROOT_BODY].add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                 pos=[2.2, -2.2, 0.35], xyaxes=[0.707, 0.707, 0, -0.074, 0.074, 0.994])

    for name in cfg.actuated_joints:
        kp, kd = pd_gains(name, cfg)
        jp = joint_by_name[name]
        act = spec.add_actuator(name=name.removesuffix("_joint"), target=name,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kd)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-jp.effort_limit, jp.effort_limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    home = home_joint_pos(cfg.actuated_joints)
    spec.add_key(name="home", qpos=[*HOME_PELVIS_POS_M, 1.0, 0.0, 0.0, 0.0, *home], ctrl=list(home))
    from lwbc.robot.sensors import add_observation_sensors  # local: sensors builds on this module
    add_observation_sensors(spec, cfg)
    return spec


def build_g1_model(cfg: G1Cfg | None = None) -> mujoco.MjModel:
    """Compile the G1 model. Bodies left without a joint (the locked waist links) are fused
    into their parent, so the 27-DoF model has 28 links: the pelvis and one per joint. With
    ``cfg.mjcf`` the external model is loaded and adapted instead (:mod:`lwbc.robot.external`)."""
    if cfg is not None and cfg.mjcf:
        from lwbc.robot.external import build_external_g1_model  # local: external builds on this module

        return build_external_g1_model(cfg)
    spec = build_g1_spec(cfg)
    spec.compiler.fusestatic = True
    return spec.compile()


def standing_height_m(model: mujoco.MjModel) -> float:
    """Pelvis height at the home keyframe."""
    return float(model.key_qpos[model.key("home").id][2])


def check_joint_names(found: list[str], expected: tuple[str, ...], source: str) -> None:
    """Raise one message listing missing and extra joints when ``found`` differs from ``expected``."""
    missing = [n for n in expected if n not in found]
    extra = [n for n in found if n not in expected]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing joints: {', '.join(missing)}")
        if extra:
            parts.append(f"extra joints: {', '.join(extra)}")
        raise LwbcError(f"{source}: the model's joints do not match the G1's ({'; '.join(parts)}); "
                        f"expected, in order: {', '.join(expected)}")


__all__ = [
    "G1Cfg", "make_g1_cfg", "build_g1_spec", "build_g1_model", "pd_gains", "joint_armature",
    "home_joint_pos", "standing_height_m", "check_joint_names", "LOCKED_FOR_27",
    "ROOT_BODY", "FLOATING_JOINT", "FLOOR_GEOM", "FOOT_BODIES",
]
