"""Joint-name tables of the BVH skeleton flavours and matching a file's skeleton to one.

Flavours, recognised by joint names (case-insensitive, see ``FLAVOURS``):

- ``daz``: the Daz-friendly CMU conversion (``hip``, ``abdomen``, ``chest``, ``lThigh``,
  ``lShin``, ``lFoot``, ``lShldr``, ``lForeArm``, ``lHand``); lengths in centimetres and frame 0
  is an added T-pose, dropped by default.
- ``motionbuilder``: ``Hips``, ``LeftUpLeg``, ``LeftLeg``, ``LeftFoot``, ``LeftArm``, ...;
  lengths in CMU units (0.056444 m).
- ``cmu``: the raw CMU/ASF names (``lfemur``, ``ltibia``, ``lhumerus``, ``lradius``, ...);
  CMU units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from lwbc.errors import LwbcError

CMU_SCALE_M = 0.056444
"""Metres per CMU length unit ((1/0.45) inch)."""
CENTIMETRE_M = 0.01


@dataclass(frozen=True)
class BvhFlavour:
    """A naming convention: BVH joint names per canonical role, plus its file conventions."""

    name: str
    joints: dict[str, tuple[str, ...]]
    """Canonical joint -> accepted BVH names (first found wins); ``X_end`` is X's End Site."""
    scale_m: float
    """Metres per length unit in files of this flavour."""
    tpose_first_frame: bool
    """Whether frame 0 is an added T-pose that is not part of the motion."""


def _sides(left: dict[str, tuple[str, ...]], right: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    return {**{f"left_{k}": v for k, v in left.items()}, **{f"right_{k}": v for k, v in right.items()}}


def _daz_side(p: str) -> dict[str, tuple[str, ...]]:
    return {"hip": (f"{p}Thigh", f"{p}ThighBend"), "knee": (f"{p}Shin",), "ankle": (f"{p}Foot",),
            "foot": (f"{p}Toe", f"{p}Foot_end"), "shoulder": (f"{p}Shldr", f"{p}ShldrBend"),
            "elbow": (f"{p}ForeArm", f"{p}ForearmBend"), "wrist": (f"{p}Hand",)}


def _mb_side(p: str) -> dict[str, tuple[str, ...]]:
    return {"hip": (f"{p}UpLeg",), "knee": (f"{p}Leg",), "ankle": (f"{p}Foot",),
            "foot": (f"{p}ToeBase", f"{p}Toe", f"{p}Foot_end"), "shoulder": (f"{p}Arm",),
            "elbow": (f"{p}ForeArm",), "wrist": (f"{p}Hand",)}


def _cmu_side(p: str) -> dict[str, tuple[str, ...]]:
    # ASF bones are named after the segment that starts at the joint: lfemur starts at the hip.
    return {"hip": (f"{p}femur",), "knee": (f"{p}tibia",), "ankle": (f"{p}foot",),
            "foot": (f"{p}toes", f"{p}foot_end"), "shoulder": (f"{p}humerus",),
            "elbow": (f"{p}radius",), "wrist": (f"{p}wrist",)}


FLAVOURS: tuple[BvhFlavour, ...] = (
    BvhFlavour("daz", {"pelvis": ("hip",), "neck": ("neck",), "head": ("head",),
                       **_sides(_daz_side("l"), _daz_side("r"))}, CENTIMETRE_M, True),
    BvhFlavour("motionbuilder", {"pelvis": ("Hips",), "neck": ("Neck1", "Neck"), "head": ("Head",),
                                 **_sides(_mb_side("Left"), _mb_side("Right"))}, CMU_SCALE_M, False),
    BvhFlavour("cmu", {"pelvis": ("root", "hips", "hip"), "neck": ("upperneck", "lowerneck"), "head": ("head",),
                       **_sides(_cmu_side("l"), _cmu_side("r"))}, CMU_SCALE_M, False),
)
"""The supported naming flavours, in the order ties are broken."""


def match_flavour(names: Sequence[str], where: str) -> tuple[BvhFlavour, dict[str, int]]:
    """The flavour whose table maps most of a skeleton's joint ``names``, with canonical role -> BVH
    joint index.

    Raises when even the best flavour lacks a required joint, listing what is missing and the
    file's joints that no table knows.
    """
    index = {n.lower(): i for i, n in enumerate(names)}
    best, best_found = FLAVOURS[0], {}
    for flavour in FLAVOURS:
        found = {role: index[c.lower()] for role, cands in flavour.joints.items()
                 for c in reversed(cands) if c.lower() in index}
        if len(found) > len(best_found):
            best, best_found = flavour, found
    missing = [role for role in best.joints if role not in best_found]
    if missing:
        known = {c.lower() for f in FLAVOURS for cands in f.joints.values() for c in cands}
        unknown = [n for n in names if n.lower() not in known and "_end" not in n]
        wanted = "; ".join(f"{role}: {' or '.join(best.joints[role])}" for role in missing)
        raise LwbcError(f"{where}: unknown joint names, cannot map the skeleton to the canonical joints. "
                        f"Closest flavour {best.name!r} lacks {wanted}. Unmapped joints in the file: "
                        f"{', '.join(unknown[:20]) or 'none'}{' ...' if len(unknown) > 20 else ''}. "
                        f"Valid flavours: {', '.join(f.name for f in FLAVOURS)}")
    return best, best_found
