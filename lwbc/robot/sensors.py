"""Sensors that let the batched simulator read everything observations and rewards need.

``mujoco.rollout`` returns ``sensordata`` with a leading world axis, so anything expressed as a
sensor arrives vectorised over worlds without a Python loop. The groups, in ``sensordata`` order:

- ``keypoint_pos_w``: ``framepos`` of the 7 ``kp_*`` sites (world frame, m), 21 values;
- ``foot_lin_vel_w``: ``framelinvel`` of the two foot keypoint sites (world frame, m/s), 6 values;
- ``foot_contact_force``: ``touch`` of a box site around each sole (N), the summed normal force
  of the contacts inside the box, 2 values.

Actuator torques are not sensors: the simulator evaluates the position actuators' affine law
from the state (see ``lwbc.sim.batch``), which keeps the model editable (an actuator can be
deleted from the spec without dangling sensor references).

MuJoCo evaluates sensors inside ``mj_forward``, before integrating, so after ``mj_step`` they
describe the state one physics step before the returned ``qpos``/``qvel``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.g1_table import BODIES
from lwbc.robot.joints import KEYPOINT_NAMES

from lwbc.robot.config import G1Cfg

FOOT_SIDES: tuple[str, ...] = ("left", "right")
"""Order of the per-foot sensor values."""

SOLE_SITE_MARGIN_M = 0.02
"""Extra room around the sole capsules so contact points stay inside the touch box when the
capsules sink into the floor or the foot tilts."""

_KEYPOINT_SENSOR_PREFIX = "kp_pos_"
_FOOT_VEL_PREFIX = "foot_vel_"
_TOUCH_PREFIX = "foot_touch_"


def foot_body_name(side: str) -> str:
    """Name of the body that carries a foot's sole capsules."""
    return f"{side}_ankle_roll_link"


def sole_site_name(side: str) -> str:
    """Name of the touch-sensor box site under a foot."""
    return f"{side}_sole"


def sole_box(side: str, margin_m: float = SOLE_SITE_MARGIN_M) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-sizes (foot body frame) of a box enclosing the sole capsules plus a margin."""
    body = next((b for b in BODIES if b.name == foot_body_name(side)), None)
    if body is None:
        raise LwbcError(f"no foot body {foot_body_name(side)!r}; valid sides: {', '.join(FOOT_SIDES)}")
    points, radii = [], []
    for g in body.geoms:
        if g.foot and g.fromto is not None:
            points += [g.fromto[:3], g.fromto[3:]]
            radii += [g.size[0], g.size[0]]
    if not points:
        raise LwbcError(f"foot body {body.name!r} has no sole capsules in the parameter table")
    pts = np.asarray(points, dtype=np.float64)
    r = np.asarray(radii)[:, None]
    lo = np.min(pts - r, axis=0) - margin_m
    hi = np.max(pts + r, axis=0) + margin_m
    return (lo + hi) / 2.0, (hi - lo) / 2.0


def add_observation_sensors(spec: mujoco.MjSpec, cfg: G1Cfg) -> None:
    """Add the sole touch sites and the observation sensors (see the module docstring) to ``spec``.

    Expects the ``kp_*`` keypoint sites. ``cfg`` is the robot's build configuration; the 27- and
    29-DoF variants carry the same sensors (neither the feet nor the keypoints depend on it).
    """
    del cfg  # same sensor set for every variant
    for side in FOOT_SIDES:
        centre, half = sole_box(side)
        spec.body(foot_body_name(side)).add_site(
            name=sole_site_name(side), type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(centre),
            size=list(half), group=5, rgba=[0.9, 0.6, 0.1, 0.2])
    site = mujoco.mjtObj.mjOBJ_SITE
    for keypoint in KEYPOINT_NAMES:
        spec.add_sensor(name=f"{_KEYPOINT_SENSOR_PREFIX}{keypoint}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=site, objname=f"kp_{keypoint}")
    for side in FOOT_SIDES:
        spec.add_sensor(name=f"{_FOOT_VEL_PREFIX}{side}", type=mujoco.mjtSensor.mjSENS_FRAMELINVEL,
                        objtype=site, objname=f"kp_{side}_foot")
    for side in FOOT_SIDES:
        spec.add_sensor(name=f"{_TOUCH_PREFIX}{side}", type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=site, objname=sole_site_name(side))


@dataclass(frozen=True)
class SensorIndex:
    """Where each sensor group lives in a compiled model's ``sensordata``."""

    keypoint_pos_w: slice
    """7 x 3 keypoint positions, keypoint-major."""
    foot_lin_vel_w: slice
    """2 x 3 foot velocities, left then right."""
    foot_contact_force: slice
    """Left and right summed normal contact force."""


def _group(model: mujoco.MjModel, names: list[str]) -> slice:
    """Contiguous ``sensordata`` slice covering the named sensors, which must be stored in order."""
    try:
        ids = [model.sensor(n).id for n in names]
    except KeyError as error:
        raise LwbcError(f"the model lacks observation sensor {error}; build it with build_g1_model") from None
    adr = model.sensor_adr[ids]
    dim = model.sensor_dim[ids]
    if np.any(adr[1:] != adr[:-1] + dim[:-1]):
        raise LwbcError(f"observation sensors {names[0]}..{names[-1]} are not stored contiguously")
    return slice(int(adr[0]), int(adr[-1] + dim[-1]))


def sensor_index(model: mujoco.MjModel) -> SensorIndex:
    """Locate the observation sensor groups in ``model.sensordata``."""
    return SensorIndex(
        keypoint_pos_w=_group(model, [f"{_KEYPOINT_SENSOR_PREFIX}{k}" for k in KEYPOINT_NAMES]),
        foot_lin_vel_w=_group(model, [f"{_FOOT_VEL_PREFIX}{s}" for s in FOOT_SIDES]),
        foot_contact_force=_group(model, [f"{_TOUCH_PREFIX}{s}" for s in FOOT_SIDES]),
    )


__all__ = [
    "FOOT_SIDES", "SOLE_SITE_MARGIN_M", "SensorIndex", "add_observation_sensors", "foot_body_name",
    "sensor_index", "sole_box", "sole_site_name",
]
