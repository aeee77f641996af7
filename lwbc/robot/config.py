"""The G1's build configuration, its PD gains and the model's fixed names.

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

import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1_table import HOME_JOINT_POS_RAD, JOINTS, MOTORS
from lwbc.robot.joints import JOINT_NAMES_27, JOINT_NAMES_29, LEG_JOINTS

ROOT_BODY = "pelvis"
FLOATING_JOINT = "floating_base_joint"
FLOOR_GEOM = "floor"
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")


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


__all__ = ["ROOT_BODY", "FLOATING_JOINT", "FLOOR_GEOM", "FOOT_BODIES", "G1Cfg", "make_g1_cfg", "joint_armature",
           "pd_gains", "home_joint_pos", "check_joint_names"]
