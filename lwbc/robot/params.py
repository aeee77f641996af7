"""Plain data types of the robot parameter table (no MuJoCo dependency)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MotorParams:
    """One motor type of the G1."""

    reflected_inertia: float
    """Rotor inertia seen at the joint through the gearbox (kg m^2)."""
    rotor_inertias: tuple[float, ...]
    """Inertia of each rotating stage (kg m^2)."""
    gears: tuple[float, ...]
    """Gear ratio of each stage."""
    effort_limit: float
    """Peak torque of one motor (N m)."""
    velocity_limit: float
    """Peak speed (rad/s)."""


@dataclass(frozen=True)
class JointParams:
    """One hinge joint of the G1."""

    name: str
    axis: tuple[float, float, float]
    range_rad: tuple[float, float]
    motor: str
    motors_in_parallel: int
    """Parallel-linkage joints (ankles, waist roll/pitch) are driven by two motors."""
    effort_limit: float
    """Peak joint torque (N m), already multiplied by ``motors_in_parallel``."""
    velocity_limit: float


@dataclass(frozen=True)
class GeomParams:
    """A primitive collision shape attached to a body."""

    name: str
    kind: str
    """``sphere`` or ``capsule``."""
    size: tuple[float, ...]
    pos: tuple[float, float, float] | None
    fromto: tuple[float, ...] | None
    foot: bool
    """True for the small capsules under the soles (they get the foot contact parameters)."""


@dataclass(frozen=True)
class SiteParams:
    """A named point on a body."""

    name: str
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class BodyParams:
    """One rigid link of the kinematic tree, its inertial and its geometry."""

    name: str
    parent: str
    pos: tuple[float, float, float]
    """Offset of the body frame in the parent frame (m)."""
    quat: tuple[float, float, float, float]
    """Orientation of the body frame in the parent frame (w, x, y, z)."""
    joint: str | None
    """Hinge joint connecting the body to its parent; None for the floating pelvis."""
    mass: float
    com: tuple[float, float, float]
    inertia_quat: tuple[float, float, float, float]
    diag_inertia: tuple[float, float, float]
    geoms: tuple[GeomParams, ...]
    sites: tuple[SiteParams, ...]
