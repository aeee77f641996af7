"""The paper's motion-tracking task for the teacher, on the batched simulator.

One control step: the policy's residual action is added to the reference joint angles of the
next instant, the simulator holds those absolute PD targets for 4 physics substeps, the 15
reward terms are evaluated against the reference at the new time, failed or finished worlds
are reset by reference-state initialisation, and the teacher observation is built.

Observation (316 dims, ``TEACHER_OBS_LAYOUT``): the robot state s_t (175, from the simulator)
followed by the reference s_ref (141): the reference keypoints at ``REFERENCE_OFFSETS_S``
ahead of the current time (6 frames x 7 keypoints, in the robot's current base frame) and the
reference angles of waist yaw and the 14 arm joints (relative to home).

Terminations (documented thresholds, ``TaskCfg``): the pelvis falls below 0.35 m; the base
tilts more than 60 degrees (gravity's z component in the base frame above -0.5); tracking is
lost: a keypoint's height is more than 0.3 m off its reference, or the mean distance of the 7
keypoints to their references exceeds 1.5 m (world frame). Horizontal drift is penalised by the
keypoint-tracking reward rather than terminated early: a terminating threshold of 0.5 m ended
walking episodes after about 0.7 s, before the policy could learn to step (measured in the
first 250 PPO iterations), a choice motion trackers commonly make for the same reason. Time-outs: the clip
ends (clips end cleanly, they do not loop) or the episode reaches ``episode_length_s``.

Curriculum: worlds draw hard clips with probability ``level`` (0 at the start, so only easy
clips). After every ``curriculum_window`` finished episodes, if at least 80 % of them ended
without termination and their mean keypoint-tracking reward per step is at least 0.6, the
level rises by 0.2 (up to 0.5, so easy clips keep half of the samples). Both the level and the
criterion's inputs are logged.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from lwbc.errors import LwbcError
from lwbc.robot.joints import HIP_JOINTS, JOINT_NAMES_27, LEG_JOINTS, UPPER_BODY_COMMAND_JOINTS
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.sim.observations import quat_to_rotmat
from lwbc.sim.randomization import RandomizationCfg, make_randomization_cfg
from lwbc.train import rewards as R
from lwbc.train.reference import ClipLike, ReferenceMotions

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
    reward_weights: tuple[tuple[str, float], ...] = tuple(R.REWARD_WEIGHTS.items())

    def __post_init__(self) -> None:
        unknown = set(dict(self.reward_weights)) - set(R.REWARD_WEIGHTS)
        if unknown:
            raise LwbcError(f"unknown reward terms {sorted(unknown)}; valid: {', '.join(R.REWARD_WEIGHTS)}")
        if self.action_scale_rad <= 0 or self.episode_length_s <= 0:
            raise LwbcError("action_scale_rad and episode_length_s must be positive")


def make_task_cfg(num_envs: int = 64, seed: int = 0, randomize: bool = True, **overrides: object) -> TaskCfg:
    """The paper's task; ``randomize=False`` switches randomisation and pushes off."""
    rand = make_randomization_cfg(enabled=randomize)
    return TaskCfg(num_envs=num_envs, seed=seed, randomization=rand, **overrides)  # type: ignore[arg-type]


@dataclass
class StepResult:
    """What one task step returns (arrays with a leading world axis)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    time_out: np.ndarray
    log: dict[str, float]


class TrackingTask:
    """Reference-motion tracking on N worlds."""

    def __init__(self, cfg: TaskCfg, clips: list[ClipLike]) -> None:
        self.cfg = cfg
        self.ref = ReferenceMotions(clips)
        self.sim = BatchedSim(make_sim_cfg(cfg.num_envs, seed=cfg.seed, threads=cfg.threads,
                                           randomization=cfg.randomization))
        if self.sim.num_actions != len(JOINT_NAMES_27):
            raise LwbcError("the tracking task needs the 27-DoF G1")
        self.num_envs = n = cfg.num_envs
        self.num_actions = self.sim.num_actions
        self.dt_s = self.sim.dt_s
        self.weights = dict(cfg.reward_weights)
        self.rng = np.random.default_rng(cfg.seed + 7919)
        self.home = self.sim.home_joint_pos
        self.joint_lo, self.joint_hi = self.sim.joint_lower_rad, self.sim.joint_upper_rad
        idx = {name: i for i, name in enumerate(JOINT_NAMES_27)}
        self.hip_index = np.array([idx[j] for j in HIP_JOINTS if "pitch" not in j])
        self.leg_index = np.array([idx[j] for j in LEG_JOINTS if idx[j] not in self.hip_index])
        self.command_index = np.array([idx[j] for j in UPPER_BODY_COMMAND_JOINTS])
        self.easy = np.flatnonzero(self.ref.difficulty == "easy")
        self.hard = np.flatnonzero(self.ref.difficulty == "hard")
        if len(self.easy) == 0:
            self.easy, self.hard = self.hard, self.easy
        self.level = 0.0 if cfg.curriculum and len(self.hard) else 1.0
        self._window: list[tuple[bool, float]] = []

        self.ref_offset_w = np.zeros((n, 3))
        """(N, 3) shift added to every reference position (root, keypoints). Zero for the teacher;
        the student's relative-tracking objective re-anchors the reference with it."""
        self.clip = np.zeros(n, dtype=np.int64)
        self.time_s = np.zeros(n)
        self.episode_time_s = np.zeros(n)
        self.last_action = np.zeros((n, self.num_actions))
        self.stance_time_s = np.zeros(n)
        self.episode_kp_reward = np.zeros(n)
        self.episode_steps = np.zeros(n, dtype=np.int64)
        self.episode_sums = {k: np.zeros(n) for k in self.weights}
        self.reset(np.arange(n))

    # -- episodes ----------------------------------------------------------------------------
    def _draw_clips(self, k: int) -> np.ndarray:
        use_hard = (self.rng.random(k) < self.level) & (len(self.hard) > 0)
        easy = self.easy[self.rng.integers(len(self.easy), size=k)]
        hard = self.hard[self.rng.integers(max(len(self.hard), 1), size=k) % max(len(self.hard), 1)] if len(self.hard) else easy
        return np.where(use_hard, hard, easy)

    def reset(self, world_ids: np.ndarray, clip: np.ndarray | None = None, time_s: np.ndarray | None = None) -> None:
        """Reference-state initialisation: a random clip (by curriculum) at a random phase."""
        ids = np.asarray(world_ids, dtype=np.int64)
        if len(ids) == 0:
            return
        c = self._draw_clips(len(ids)) if clip is None else np.asarray(clip, dtype=np.int64)
        if time_s is None:
            # leave at least a second of motion ahead so an episode can earn tracking reward
            latest = np.maximum(self.ref.duration_s[c] - 1.0, 0.0)
            t = self.rng.random(len(ids)) * latest
        else:
            t = np.asarray(time_s, dtype=np.float64)
        f = self.ref.frame(c, t)
        self.ref_offset_w[ids] = 0.0
        qpos = np.concatenate([f.root_pos_w, f.root_quat_w, f.joint_pos], axis=1)
        rot = quat_to_rotmat(f.root_quat_w)
        ang_b = np.einsum("nji,nj->ni", rot, f.root_ang_vel_w)
        qvel = np.concatenate([f.root_lin_vel_w, ang_b, f.joint_vel], axis=1)
        self.sim.reset(ids, qpos=qpos, qvel=qvel)
        self.clip[ids], self.time_s[ids], self.episode_time_s[ids] = c, t, 0.0
        self.last_action[ids] = 0.0
        self.stance_time_s[ids] = 0.0
        self.episode_kp_reward[ids] = 0.0
        self.episode_steps[ids] = 0
        for v in self.episode_sums.values():
            v[ids] = 0.0

    # -- observation -------------------------------------------------------------------------
    def reference_obs(self) -> np.ndarray:
        """s_ref (N, 141): future keypoints in the current base frame, and the upper-body commands."""
        sim = self.sim
        rot = sim.rot_wb
        frames = [self.ref.keypoints_at(self.clip, self.time_s + dt) for dt in REFERENCE_OFFSETS_S]
        kp_w = np.stack(frames, axis=1) + self.ref_offset_w[:, None, None, :]  # (N, 6, 7, 3)
        rel = kp_w - sim.base_pos_w[:, None, None, :]
        kp_b = np.einsum("nji,nfkj->nfki", rot, rel)
        cmd = self.ref.frame(self.clip, self.time_s).joint_pos[:, self.command_index] - self.home[self.command_index]
        return np.concatenate([kp_b.reshape(self.num_envs, -1), cmd], axis=1)

    def observation(self) -> np.ndarray:
        """Teacher observation (N, 316) = [s_t | s_ref]."""
        return np.concatenate([self.sim.teacher_state(), self.reference_obs()], axis=1).astype(np.float32)

    # -- step --------------------------------------------------------------------------------
    def next_reference_joint_pos(self) -> np.ndarray:
        """(N, 27) reference joint angles of the next control step: what residual actions add to."""
        return self.ref.frame(self.clip, self.time_s + self.dt_s).joint_pos

    def targets_from_action(self, action: np.ndarray) -> np.ndarray:
        """Absolute PD targets of a residual action (what the environment applies and students imitate)."""
        targets = self.next_reference_joint_pos() + self.cfg.action_scale_rad * action
        return np.clip(targets, self.joint_lo, self.joint_hi)

    def step(self, action: np.ndarray) -> StepResult:
        """Apply residual actions (N, 27), return observation, reward, terminations and log."""
        return self.step_targets(self.targets_from_action(np.asarray(action, dtype=np.float64)))

    def step_targets(self, targets: np.ndarray) -> StepResult:
        """Apply absolute PD targets (N, 27) (e.g. a student's), then as :meth:`step`."""
        targets = np.clip(np.asarray(targets, dtype=np.float64), self.joint_lo, self.joint_hi)
        applied = targets - self.home
        info = self.sim.step(targets)
        sim = self.sim
        self.time_s += self.dt_s
        self.episode_time_s += self.dt_s
        ref = self.ref.frame(self.clip, self.time_s)
        ref_kp_w = ref.keypoint_pos_w + self.ref_offset_w[:, None, :]

        kp_err = np.linalg.norm(sim.keypoint_pos_w - ref_kp_w, axis=-1)
        fell = sim.base_pos_w[:, 2] < self.cfg.fall_height_m
        tilted = sim.projected_gravity_b[:, 2] > self.cfg.max_tilt_gravity_z
        height_err = np.abs(sim.keypoint_pos_w[..., 2] - ref_kp_w[..., 2])
        lost = (height_err.max(axis=1) > self.cfg.max_keypoint_height_err_m) | (kp_err.mean(axis=1) > self.cfg.max_keypoint_err_m)
        terminated = fell | tilted | lost | info.failed
        time_out = ~terminated & ((self.time_s >= self.ref.duration_s[self.clip])
                                  | (self.episode_time_s >= self.cfg.episode_length_s))

        self.stance_time_s = R.update_stance_time(self.stance_time_s, sim.foot_contact_force, self.dt_s)
        terms = {
            "lin_vel_z": R.compute_lin_vel_z(sim.base_lin_vel_b),
            "ang_vel_xy": R.compute_ang_vel_xy(sim.base_ang_vel_b),
            "joint_torque": R.compute_joint_torque(sim.actuator_torque),
            "joint_acc": R.compute_joint_acc(sim.joint_acc),
            "action_rate": R.compute_action_rate(applied, self.last_action),
            "energy": R.compute_energy(sim.actuator_torque, sim.joint_vel),
            "termination": R.compute_termination(terminated),
            "joint_limit": R.compute_joint_limit(sim.joint_pos, self.joint_lo, self.joint_hi),
            "orientation": R.compute_orientation(sim.projected_gravity_b),
            "feet_slide": R.compute_feet_slide(sim.foot_contact_force, sim.foot_lin_vel_w),
            "hip_deviation": R.compute_joint_deviation(sim.joint_pos, self.home, self.hip_index),
            "leg_deviation": R.compute_joint_deviation(sim.joint_pos, self.home, self.leg_index),
            "keypoint_tracking": R.compute_keypoint_tracking(sim.keypoint_pos_w, ref_kp_w),
            "joint_tracking": R.compute_joint_tracking(sim.joint_pos, ref.joint_pos),
            "single_stance": R.compute_single_stance(self.stance_time_s, ref.keypoint_pos_w[:, 5:7, 2]),
        }
        reward = np.zeros(self.num_envs)
        log: dict[str, float] = {}
        for name, value in terms.items():
            weighted = self.weights[name] * value
            reward += weighted
            self.episode_sums[name] += value
            log[f"Reward/{name}"] = float(np.mean(value))
        # rewards are per control step; scale by dt so returns do not depend on the control rate
        reward *= self.dt_s
        self.last_action = applied
        self.episode_kp_reward += terms["keypoint_tracking"]
        self.episode_steps += 1

        done = terminated | time_out
        done_ids = np.flatnonzero(done)
        log.update(self._finish_episodes(done_ids, terminated))
        log["Task/mean_keypoint_err_m"] = float(kp_err.mean())
        log["Termination/fall"] = float(fell.mean())
        log["Termination/tilt"] = float(tilted.mean())
        log["Termination/tracking_lost"] = float(lost.mean())
        log["Task/sim_failures_total"] = float(info.failures_total)
        self.reset(done_ids)
        return StepResult(obs=self.observation(), reward=reward, terminated=terminated,
                          time_out=time_out, log=log)

    def _finish_episodes(self, ids: np.ndarray, terminated: np.ndarray) -> dict[str, float]:
        out: dict[str, float] = {"Curriculum/level": self.level}
        if len(ids) == 0:
            return out
        for w in ids:
            if self.ref.difficulty[self.clip[w]] == "easy" or self.level > 0:
                steps = max(int(self.episode_steps[w]), 1)
                self._window.append((not bool(terminated[w]), float(self.episode_kp_reward[w]) / steps))
        out["Episode/termination_rate"] = float(np.mean(terminated[ids]))
        out["Episode/length_s"] = float(np.mean(self.episode_time_s[ids]))
        if self.cfg.curriculum and len(self._window) >= self.cfg.curriculum_window:
            success = float(np.mean([s for s, _ in self._window]))
            kp = float(np.mean([k for _, k in self._window]))
            out["Curriculum/success_rate"], out["Curriculum/keypoint_reward"] = success, kp
            if success >= 0.8 and kp >= 0.6 and len(self.hard):
                self.level = min(self.level + self.cfg.curriculum_step, self.cfg.curriculum_max_level)
            self._window.clear()
        return out

    # -- exact resume ------------------------------------------------------------------------
    def get_state(self) -> tuple[dict[str, np.ndarray], str]:
        """Everything that evolves during training: arrays, plus JSON for RNG states and scalars."""
        arrays = {"clip": self.clip, "time_s": self.time_s, "episode_time_s": self.episode_time_s,
                  "ref_offset_w": self.ref_offset_w,
                  "last_action": self.last_action, "stance_time_s": self.stance_time_s,
                  "episode_kp_reward": self.episode_kp_reward, "episode_steps": self.episode_steps}
        arrays.update({f"sum_{k}": v for k, v in self.episode_sums.items()})
        sim_arrays, sim_json = self.sim.get_state()
        arrays.update({f"sim_{k}": v for k, v in sim_arrays.items()})
        meta = {"level": self.level, "window": self._window, "rng": self.rng.bit_generator.state,
                "sim": json.loads(sim_json)}
        return {k: np.array(v, copy=True) for k, v in arrays.items()}, json.dumps(meta)

    def set_state(self, arrays: dict[str, np.ndarray], meta_json: str) -> None:
        """Restore what :meth:`get_state` returned (same config and clips)."""
        meta = json.loads(meta_json)
        for k in ("clip", "time_s", "episode_time_s", "ref_offset_w", "last_action", "stance_time_s",
                  "episode_kp_reward", "episode_steps"):
            # states saved before the relative-tracking offset existed had it at zero
            getattr(self, k)[...] = arrays[k] if k in arrays or k != "ref_offset_w" else 0.0
        for k, v in self.episode_sums.items():
            v[...] = arrays[f"sum_{k}"]
        self.level = float(meta["level"])
        self._window = [tuple(x) for x in meta["window"]]  # type: ignore[misc]
        self.rng.bit_generator.state = meta["rng"]
        self.sim.set_state({k[4:]: v for k, v in arrays.items() if k.startswith("sim_")}, json.dumps(meta["sim"]))

    def close(self) -> None:
        """Stop the simulator's threads."""
        self.sim.close()
