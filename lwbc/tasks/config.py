"""The tracking task's configuration (:class:`TaskCfg`), its presets' factory and the settings a
policy's contract fixes (PD gains, observation set, per-joint action scales)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lwbc.errors import LwbcError, choices_message
from lwbc.sim.layout import TEACHER_REFERENCE_LAYOUTS
from lwbc.sim.randomization import RandomizationCfg, make_randomization_cfg
from lwbc.tasks import rewards, terms

REFERENCE_OFFSETS_S: tuple[float, ...] = (0.02, 0.1, 0.2, 0.3, 0.4, 0.5)
"""Look-ahead of the 6 reference keypoint frames in the teacher observation."""


@dataclass(frozen=True)
class TaskCfg:
    """The tracking task."""

    num_envs: int = 64
    seed: int = 0
    threads: int = 0
    randomization: RandomizationCfg = field(default_factory=make_randomization_cfg)
    """Domain randomisation and pushes: on by default, as in the paper."""
    action_scale_rad: float = 0.25
    """Residual scale: target = reference joint angle + scale * action."""
    episode_length_s: float = 10.0
    fall_height_m: float = 0.35
    max_tilt_gravity_z: float = -0.5
    max_keypoint_err_m: float = 1.5
    """Terminate when the mean keypoint distance to the reference exceeds this (the body drifted away)."""
    max_keypoint_height_err_m: float = 0.3
    """Terminate when any keypoint's height is this far from its reference (fall, stumble, missed lift)."""
    curriculum: bool = True
    curriculum_window: int = 64
    curriculum_step: float = 0.2
    curriculum_max_level: float = 0.5
    reward_weights: tuple[tuple[str, float], ...] = tuple(rewards.REWARD_WEIGHTS.items())
    """Weights of the preset's reward terms (every term of the preset, by name)."""
    preset: str = "paper"
    """Reward and termination tables (:mod:`lwbc.tasks.terms`): ``paper`` or ``tracker``."""
    observation: str = "paper"
    """Teacher observation set: ``paper`` (316 dims) or ``tracker`` (379: full joint and anchor reference)."""
    leg_natural_freq_hz: float = 30.0
    """Natural frequency of the leg PD loops (the upper body uses the model's 10 Hz)."""
    action_scale_effort_fraction: float = 0.0
    """When > 0, the residual scale of each joint is this fraction of effort limit / kp (rad);
    0 uses ``action_scale_rad`` for every joint."""
    penalty_ramp_env_steps: float = 0.0
    """Regularisers rise linearly from 10 % to full weight over this many env steps (0: full from the start)."""
    adaptive_sampling: bool = False
    """Draw start phases where episodes fail (:class:`~lwbc.tasks.sampling.PhaseSampler`) instead of uniformly."""
    terminate: bool = True
    """Apply the preset's terminations (evaluation applies its own success rule and switches them off)."""
    auto_reset: bool = True
    """Reset the worlds whose episode ended at the end of each :meth:`TrackingTask.step` (training).
    Off, a finished world stays as it is until an explicit ``reset(ids, clip=..., time_s=...)``
    (evaluation: episodes end where they end)."""
    max_anchor_height_err_m: float = 0.25
    max_foot_height_err_m: float = 0.25
    max_hand_height_err_m: float = 0.4
    max_gravity_err: float = 0.8
    """Norm of the difference between the robot's and the reference's projected gravity."""
    max_heading_err_rad: float = 0.8
    max_anchor_drift_m: float = 0.5
    """Horizontal distance of the pelvis from the reference pelvis (tracker preset)."""
    action_scale_per_joint: tuple[float, ...] = ()
    """When given (27 values), the residual scale of each joint; overrides the two fields above
    (evaluation and distillation take it from the teacher checkpoint's contract)."""
    robot_mjcf: str = ""
    """An external G1 MJCF to simulate instead of the built-in model (sim2sim evaluation, ``lwbc eval --mjcf``)."""
    clip_start_share: float = 0.0
    """Share of the resets (those without a given phase) that start at the clip's first frame
    instead of a random phase. Every evaluation episode and every text command starts there, from
    rest, while uniform reference-state initialisation starts a few per cent of training episodes
    in a clip's first half second (``lwbc train student --clip-start-share``)."""

    def __post_init__(self) -> None:
        if self.preset not in terms.PRESETS:
            raise LwbcError(choices_message("task preset", self.preset, terms.PRESETS))
        if self.observation not in TEACHER_REFERENCE_LAYOUTS:
            raise LwbcError(choices_message("teacher observation", self.observation, tuple(TEACHER_REFERENCE_LAYOUTS)))
        table = terms.reward_table(self.preset)
        names = set(dict(self.reward_weights))
        if names != set(table):
            unknown, missing = sorted(names - set(table)), sorted(set(table) - names)
            raise LwbcError(f"reward weights of preset {self.preset!r}: unknown {unknown}, missing {missing}; "
                            f"valid: {', '.join(table)}")
        if self.action_scale_rad <= 0 or self.episode_length_s <= 0 or self.action_scale_effort_fraction < 0:
            raise LwbcError("action_scale_rad and episode_length_s must be positive, action_scale_effort_fraction >= 0")
        if self.leg_natural_freq_hz <= 0 or self.penalty_ramp_env_steps < 0:
            raise LwbcError("leg_natural_freq_hz must be positive and penalty_ramp_env_steps >= 0")
        if not 0.0 <= self.clip_start_share <= 1.0:
            raise LwbcError(f"clip_start_share must be within [0, 1], got {self.clip_start_share}")


TRACKER_JOINT_OFFSET_RAD = (-0.01, 0.01)
"""Calibration-offset randomisation of the tracker preset: at ±0.05 rad and leg gains of 30 Hz
the offset was an unobserved bias of up to ±45 N m; ±0.01 rad at 10 Hz is about ±1 N m."""


TRACKER_PUSH_INTERVAL_S = (1.0, 3.0)
"""Pushes (the paper's +-1 m/s) every 1-3 s of simulated time in training, so that the policy
meets them as often as the tracking suite (every 1-2 s) hands them out; the paper's 10-15 s
gave almost no built-in clip (all <= 8 s) a push."""


def task_overrides_for_contract(contract: object) -> dict[str, object]:
    """The task settings a policy's contract fixes: the robot's leg PD frequency, and for a
    teacher its observation set (from the reference layout) and per-joint residual scale.
    Build the task that evaluates or distils the policy with these."""
    out: dict[str, object] = {"leg_natural_freq_hz": float(getattr(contract, "leg_natural_freq_hz", 30.0))}
    if getattr(contract, "action_offset", "home") == "reference_joint_pos":
        reference = tuple(tuple(b) for b in contract.layouts.get("reference", ()))  # type: ignore[attr-defined]
        matches = [name for name, layout in TEACHER_REFERENCE_LAYOUTS.items() if tuple(layout) == reference]
        if not matches:
            raise LwbcError(f"the policy's reference layout {list(reference)} is none of this lwbc's "
                            f"({', '.join(TEACHER_REFERENCE_LAYOUTS)})")
        out["observation"] = matches[0]
        out["action_scale_per_joint"] = tuple(float(x) for x in contract.action_scale)  # type: ignore[attr-defined]
    return out


TRACKER_MAX_ANCHOR_DRIFT_M = 0.35
"""The tracker preset's drift termination: below the 0.45 m or so of pelvis drift at which the
evaluation's keypoint rule (mean distance 0.5 m) fails an episode, so training ends an episode
where evaluation would (0.5 m never fired in training; see ``anchor_pos`` in :mod:`lwbc.tasks.terms`)."""


def make_task_cfg(num_envs: int = 64, seed: int = 0, randomize: bool = True, preset: str = "paper",
                  **overrides: object) -> TaskCfg:
    """The tracking task; ``preset`` ``paper`` (the paper's MDP) or ``tracker`` (see the module doc);
    ``randomize=False`` switches randomisation and pushes off."""
    if preset == "tracker":
        rand = make_randomization_cfg(enabled=randomize, default_joint_pos_offset_rad=TRACKER_JOINT_OFFSET_RAD,
                                      push_interval_s=TRACKER_PUSH_INTERVAL_S)
        base: dict[str, object] = dict(
            preset="tracker", observation="tracker", leg_natural_freq_hz=10.0, action_scale_effort_fraction=0.25,
            penalty_ramp_env_steps=2e7, adaptive_sampling=True, curriculum=False,
            max_anchor_drift_m=TRACKER_MAX_ANCHOR_DRIFT_M,
            reward_weights=tuple((k, t.weight) for k, t in terms.TRACKER_REWARDS.items()))
    elif preset == "paper":
        rand, base = make_randomization_cfg(enabled=randomize), {}
    else:
        raise LwbcError(choices_message("task preset", preset, terms.PRESETS))
    if "randomization" not in overrides:
        base["randomization"] = rand
    return TaskCfg(num_envs=num_envs, seed=seed, **{**base, **overrides})  # type: ignore[arg-type]
