"""The sim2sim variant G1 (``lwbc export --mjcf``): lwbc's model with other physics, written as MJCF.

The model the sim2sim tests and the README's figures use; :mod:`lwbc.robot.external` loads it
(or any G1 MJCF with the standard joint names) back.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.external import mjcf_sha256
from lwbc.robot.g1 import build_g1_spec


def _swap_children(parent: ET.Element, first: str, second: str) -> None:
    kids = list(parent)
    i = next(k for k, e in enumerate(kids) if e.get("name") == first)
    j = next(k for k, e in enumerate(kids) if e.get("name") == second)
    a, b = kids[i], kids[j]
    parent.remove(a)
    parent.remove(b)
    lo, hi = sorted((i, j))
    parent.insert(lo, b if lo == i else a)
    parent.insert(hi, a if lo == i else b)


def write_variant_mjcf(path: str | Path, seed: int = 0) -> dict[str, Any]:
    """Write lwbc's 27-DoF G1 with the sim2sim changes below to ``path``; returns what changed.

    Link masses and inertias x U(0.85, 1.15) per link, sole friction 0.9 (0.6) on a 0.8 (1.0) floor,
    collision capsules and spheres 20 % thicker (soles 10 %), physics at 250 Hz (200), the right leg
    and arm declared before the left ones and the actuators in reverse order.
    """
    rng = np.random.default_rng(seed)
    spec = build_g1_spec()
    scales = {}
    for body in spec.bodies:
        if body.name == "world":
            continue
        scale = float(rng.uniform(0.85, 1.15))
        body.mass = body.mass * scale
        body.inertia = np.asarray(body.inertia) * scale
        scales[body.name] = scale
    for geom in spec.geoms:
        if geom.name == "floor":
            geom.friction = [0.8, 0.005, 0.0001]
        elif geom.contype and geom.type in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE):
            sole = geom.priority > 0
            geom.size = [geom.size[0] * (1.1 if sole else 1.2), geom.size[1], geom.size[2]]
            if sole:
                geom.friction = [0.9, 0.005, 0.0001]
    spec.option.timestep = 1.0 / 250.0
    spec.modelname = f"unitree_g1_27dof_variant_seed{seed}"
    root = ET.fromstring(spec.to_xml())
    pelvis = root.find(".//body[@name='pelvis']")
    torso = root.find(".//body[@name='waist_yaw_link']")
    if pelvis is None or torso is None:
        raise LwbcError("the built-in G1 lacks its pelvis or waist body; cannot write the variant")
    _swap_children(pelvis, "left_hip_pitch_link", "right_hip_pitch_link")
    arms_parent = root.find(".//body[@name='left_shoulder_pitch_link']/..")
    if arms_parent is not None:
        _swap_children(arms_parent, "left_shoulder_pitch_link", "right_shoulder_pitch_link")
    actuators = root.find("actuator")
    if actuators is not None:
        items = list(actuators)
        for item in items:
            actuators.remove(item)
        actuators.extend(reversed(items))
    out = Path(path)
    out.write_text(ET.tostring(root, encoding="unicode"))
    masses = np.array(list(scales.values()))
    return {"path": str(out), "sha256": mjcf_sha256(out), "model": spec.modelname, "seed": seed,
            "link_mass_scale_min": float(masses.min()), "link_mass_scale_max": float(masses.max()),
            "changes": "link masses x0.85-1.15, sole friction 0.9 on a 0.8 floor, collision geoms thicker, "
                       "physics 250 Hz, right limbs declared first, actuators reversed"}


__all__ = ["write_variant_mjcf"]
