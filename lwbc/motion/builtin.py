"""The built-in captioned motion library: deterministic procedural human motions, no data files.

Each recipe drives the rigid skeleton of :mod:`lwbc.motion.procedural` with continuous-time
inputs on a 500 Hz grid (``FINE_RATE_HZ``: footstep plans, keyframed gestures), which are then
sampled at the requested frame rate, so a motion is the same at any fps. Left/right variants are
exact mirror images of their right/left recipe. Every motion starts and ends in a relaxed
standing pose.

This module holds the catalogue (names, captions, difficulty, duration, recipe) and renders it;
the recipes themselves are in :mod:`lwbc.motion.builtin_locomotion` (walking, running, side
steps, turns) and :mod:`lwbc.motion.builtin_whole_body` (standing, gestures, squats, the bow, the
kick, jumps), built from the shared pieces of :mod:`lwbc.motion.builtin_kit`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lwbc.errors import LwbcError
from lwbc.motion.balance import balance_pelvis
from lwbc.motion.builtin_kit import Build
from lwbc.motion.builtin_locomotion import run_forward, shuffle, side_step, step_in_place, turn, walk, walk_turn
from lwbc.motion.builtin_whole_body import CLAP, bow, jump, kick, raise_arms, squat, stand_still, wave
from lwbc.motion.gait import flight_intervals, pelvis_height
from lwbc.motion.procedural import BodyInputs, assemble_joints, hip_positions, pelvis_rotations
from lwbc.motion.skeleton import HumanMotion, mirror_human_joints

GENERATOR_VERSION = 2
FINE_RATE_HZ = 500.0


@dataclass(frozen=True)
class _Recipe:
    name: str
    captions: tuple[str, ...]
    difficulty: str
    duration_s: float
    build: Build


# ---------------------------------------------------------------- catalogue

_RECIPES: tuple[_Recipe, ...] = (
    _Recipe("stand_still", ("a person stands still", "someone stands in place and waits",
                            "a person is standing relaxed without moving"), "easy", 5.0, stand_still),
    _Recipe("walk_forward_slow", ("a person walks forward slowly", "someone strolls ahead at a leisurely pace",
                                  "a person takes slow steps forward"), "easy", 8.0, walk(0.6, 6.6, 1.0)),
    _Recipe("walk_forward", ("a person walks forward", "someone walks straight ahead at a normal pace",
                             "a person walks forward a few steps and stops"), "easy", 7.0, walk(1.1, 5.6, 1.2)),
    _Recipe("walk_forward_brisk", ("a person walks forward briskly", "someone walks quickly straight ahead",
                                   "a person walks fast in a hurry"), "hard", 7.0, walk(1.36, 5.6, 1.4)),
    _Recipe("walk_backward", ("a person walks backward", "someone steps backwards slowly",
                              "a person walks back a few steps"), "easy", 7.0, walk(-0.5, 5.6, 1.0)),
    _Recipe("walk_then_stop", ("a person walks forward and then stops", "someone walks ahead, stops and stands still",
                               "a person takes a few steps and comes to a halt"), "easy", 8.0, walk(1.1, 4.5, 1.2)),
    _Recipe("run_forward", ("a person runs forward", "someone jogs quickly straight ahead",
                            "a person starts running and then slows to a stop"), "hard", 7.0, run_forward),
    _Recipe("side_step_left", ("a person side steps to the left", "someone steps sideways to their left",
                               "a person moves to the left with side steps"), "easy", 7.0, side_step),
    _Recipe("shuffle_left_then_right", (
        "a person shuffles from right to left, then shuffles back to the right",
        "someone shuffles to the left and then back to the right",
        "a person side steps left and then returns to the right"), "easy", 8.0, shuffle),
    _Recipe("turn_left", ("a person turns to the left", "someone turns ninety degrees to their left in place",
                          "a person rotates left on the spot"), "easy", 5.0, turn(0.5 * np.pi, 3.4)),
    _Recipe("turn_around", ("a person turns around", "someone turns around in place to face the other way",
                            "a person spins around to look behind"), "easy", 6.0, turn(np.pi, 4.4)),
    _Recipe("walk_turn_left", ("a person walks forward and turns left", "someone walks and curves to the left",
                               "a person walks ahead and makes a left turn"), "easy", 8.0, walk_turn),
    _Recipe("step_in_place", ("a person steps in place", "someone marches on the spot",
                              "a person lifts their feet alternately without moving"), "easy", 6.0, step_in_place),
    _Recipe("wave_right_hand", ("a person waves with the right hand", "someone raises their right hand and waves",
                                "a person waves hello with the right hand"), "easy", 6.2, wave((1,))),
    _Recipe("wave_both_hands", ("a person waves both hands", "someone waves with both hands above the head",
                                "a person raises both hands and waves them"), "easy", 6.2, wave((0, 1))),
    _Recipe("raise_right_arm", ("a person raises the right arm", "someone lifts their right arm up over the head",
                                "a person puts the right hand up and lowers it"), "easy", 5.6, raise_arms((1,))),
    _Recipe("raise_both_arms", ("a person raises both arms", "someone lifts both arms above the head",
                                "a person puts both hands up in the air"), "easy", 5.6, raise_arms((0, 1))),
    _Recipe("clap", ("a person claps hands", "someone claps their hands in front of the chest",
                     "a person applauds"), "easy", 6.2, CLAP),
    _Recipe("squat", ("a person squats down and stands up", "someone does two squats",
                      "a person bends the knees to squat and rises again"), "easy", 7.2, squat),
    _Recipe("bow", ("a person bows", "someone bends forward at the waist in a bow",
                    "a person takes a bow and stands back up"), "easy", 5.0, bow),
    _Recipe("kick_right", ("a person kicks with the right foot", "someone does a front kick with the right leg",
                           "a person kicks forward with the right leg"), "hard", 5.0, kick),
    _Recipe("jump_in_place", ("a person jumps in place", "someone jumps up and down twice",
                              "a person hops on the spot with both feet"), "hard", 6.0, jump),
)

_MIRRORS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("side_step_right", "side_step_left", ("a person side steps to the right", "someone steps sideways to their right",
                                           "a person moves to the right with side steps")),
    ("shuffle_right_then_left", "shuffle_left_then_right", (
        "a person shuffles from left to right, then shuffles back to the left",
        "someone shuffles to the right and then back to the left",
        "a person side steps right and then returns to the left")),
    ("turn_right", "turn_left", ("a person turns to the right", "someone turns ninety degrees to their right in place",
                                 "a person rotates right on the spot")),
    ("walk_turn_right", "walk_turn_left", ("a person walks forward and turns right",
                                           "someone walks and curves to the right",
                                           "a person walks ahead and makes a right turn")),
    ("wave_left_hand", "wave_right_hand", ("a person waves with the left hand", "someone raises their left hand and waves",
                                           "a person waves hello with the left hand")),
    ("raise_left_arm", "raise_right_arm", ("a person raises the left arm", "someone lifts their left arm up over the head",
                                           "a person puts the left hand up and lowers it")),
    ("kick_left", "kick_right", ("a person kicks with the left foot", "someone does a front kick with the left leg",
                                 "a person kicks forward with the left leg")),
)


def builtin_motion_names() -> list[str]:
    """Names of the built-in motions, in library order."""
    return [r.name for r in _RECIPES] + [m[0] for m in _MIRRORS]


def builtin_mirror_pairs() -> list[tuple[str, str]]:
    """(motion, the motion it is the exact mirror image of)."""
    return [(m[0], m[1]) for m in _MIRRORS]


def _render(recipe: _Recipe, fps: float) -> np.ndarray:
    """Joint positions (T, 22, 3) of a recipe sampled at ``fps``."""
    t_fine = np.linspace(0.0, recipe.duration_s, int(round(recipe.duration_s * FINE_RATE_HZ)) + 1)
    b, holds = recipe.build(t_fine)
    flights = flight_intervals(holds)

    def settle(body: BodyInputs, z_nom: np.ndarray) -> None:
        nominal = np.c_[body.pelvis_pos_w[:, :2], z_nom]
        hips = hip_positions(nominal, pelvis_rotations(body.pelvis_ypr))
        body.pelvis_pos_w[:, 2] = pelvis_height(body.t_s, z_nom, hips, z_nom, body.ankle_pos_w, flights)

    balance_pelvis(b, holds, settle)
    n = int(np.floor(recipe.duration_s * fps + 1e-9)) + 1
    return assemble_joints(b.resample(np.arange(n) / fps))


def builtin_motions(fps: float = 50.0) -> list[HumanMotion]:
    """The built-in captioned motion library (deterministic), sampled at ``fps`` frames per second."""
    if not np.isfinite(fps) or not 5.0 <= fps <= 1000.0:
        raise LwbcError(f"builtin motions: fps must be between 5 and 1000, got {fps}")
    source = {"loader": "builtin", "generator_version": GENERATOR_VERSION, "fps": float(fps)}
    by_name, out = {}, []
    for r in _RECIPES:
        by_name[r.name] = joints = _render(r, fps)
        out.append(HumanMotion(r.name, joints, float(fps), r.captions, r.difficulty,
                               {**source, "recipe": r.name, "mirror_of": None}))
    difficulty = {r.name: r.difficulty for r in _RECIPES}
    for name, base, captions in _MIRRORS:
        out.append(HumanMotion(name, mirror_human_joints(by_name[base]), float(fps), captions,
                               difficulty[base], {**source, "recipe": base, "mirror_of": base}))
    return out
