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

Presets (``TaskCfg.preset``, tables in :mod:`lwbc.tasks.terms`): ``paper`` is everything
above; ``tracker`` (``make_task_cfg(preset="tracker")``) tracks the pelvis as an anchor in
position and orientation, the keypoints relative to it, all joints, root velocities and the
feet (position, velocity, contact pattern), with penalties relative to the reference and the
effort penalties phased in; it terminates on per-body height errors (hands looser), tilt
relative to the reference, heading and anchor drift; its observation adds the full 27-joint
reference and the anchor's reference pose (``TRACKER_REFERENCE_LAYOUT``); all joints use 10 Hz
PD loops with a per-joint action scale of 0.25 * effort limit / kp; start phases are drawn
where the policy fails (:mod:`lwbc.tasks.sampling`).

Curriculum: worlds draw hard clips with probability ``level`` (0 at the start, so only easy
clips). After every ``curriculum_window`` finished episodes, if at least 80 % of them ended
without termination and their mean keypoint-tracking reward per step is at least 0.6, the
level rises by 0.2 (up to 0.5, so easy clips keep half of the samples). Both the level and the
criterion's inputs are logged.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from lwbc.errors import LwbcError
from lwbc.math import quat_to_rotmat
from lwbc.robot.joints import HIP_JOINTS, JOINT_NAMES_27, LEG_JOINTS, UPPER_BODY_COMMAND_JOINTS
from lwbc.sim.batch import BatchedSim, make_sim_cfg
from lwbc.tasks import rewards, terms
from lwbc.tasks.config import (  # noqa: F401 (named here too)
    REFERENCE_OFFSETS_S,
    TRACKER_JOINT_OFFSET_RAD,
    TRACKER_PUSH_INTERVAL_S,
    TaskCfg,
    make_task_cfg,
    task_overrides_for_contract,
)
from lwbc.tasks.reference import ClipLike, ReferenceMotions
from lwbc.tasks.sampling import PhaseSampler

_STATE_ATTRIBUTES = {"episode_kp_reward": "episode_keypoint_reward"}
"""Training-state arrays whose name differs from the attribute they restore (saved states keep their names)."""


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
                                           randomization=cfg.randomization,
                                           leg_natural_freq_hz=cfg.leg_natural_freq_hz, mjcf=cfg.robot_mjcf))
        if self.sim.num_actions != len(JOINT_NAMES_27):
            raise LwbcError("the tracking task needs the 27-DoF G1")
        self.num_envs = n = cfg.num_envs
        self.num_actions = self.sim.num_actions
        self.dt_s = self.sim.dt_s
        self.weights = dict(cfg.reward_weights)
        self.reward_terms = terms.reward_table(cfg.preset)
        self.termination_terms = terms.termination_table(cfg.preset)
        self.rng = np.random.default_rng(cfg.seed + 7919)
        self.home = self.sim.home_joint_pos
        self.joint_lo, self.joint_hi = self.sim.joint_lower_rad, self.sim.joint_upper_rad
        self.action_scale = self._action_scale(cfg)
        """(27,) residual scale per joint (rad per raw unit)."""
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
        self.sampler = PhaseSampler(self.ref.duration_s) if cfg.adaptive_sampling else None
        self.env_steps_total = 0
        """Env steps taken (all worlds), which the regularisers' phase-in follows."""

        self.ref_offset_w = np.zeros((n, 3))
        """(N, 3) shift added to every reference position (root, keypoints). Zero for the teacher;
        the student's relative-tracking objective re-anchors the reference with it."""
        self.clip = np.zeros(n, dtype=np.int64)
        self.time_s = np.zeros(n)
        self.episode_time_s = np.zeros(n)
        self.last_action = np.zeros((n, self.num_actions))
        self.last_residual = np.zeros((n, self.num_actions))
        self.stance_time_s = np.zeros(n)
        self.episode_keypoint_reward = np.zeros(n)
        self.episode_steps = np.zeros(n, dtype=np.int64)
        self.episode_sums = {k: np.zeros(n) for k in self.weights}
        self.reset(np.arange(n))

    def _action_scale(self, cfg: TaskCfg) -> np.ndarray:
        if cfg.action_scale_per_joint:
            if len(cfg.action_scale_per_joint) != self.num_actions:
                raise LwbcError(f"action_scale_per_joint has {len(cfg.action_scale_per_joint)} values, "
                                f"the robot {self.num_actions} joints")
            return np.asarray(cfg.action_scale_per_joint, np.float64)
        if cfg.action_scale_effort_fraction > 0:
            return cfg.action_scale_effort_fraction * self.sim._force_hi / self.sim._kp
        return np.full(self.num_actions, cfg.action_scale_rad)

    @property
    def regulariser_scale(self) -> float:
        """Phase-in factor of the regularisers: 0.1 at the start, 1 after ``penalty_ramp_env_steps``."""
        ramp = self.cfg.penalty_ramp_env_steps
        return 1.0 if ramp <= 0 else min(1.0, 0.1 + 0.9 * self.env_steps_total / ramp)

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
        # leave at least a second of motion ahead so an episode can earn tracking reward
        latest_all = np.maximum(self.ref.duration_s - 1.0, 0.0)
        if self.sampler is not None and clip is None and time_s is None:
            allowed = None
            if self.level < 1.0 and len(self.hard):
                allowed = np.isin(np.arange(self.ref.num_clips), self.easy) | (self.level > 0)
            c, t = self.sampler.sample(len(ids), self.rng, latest_all, allowed)
        else:
            c = self._draw_clips(len(ids)) if clip is None else np.asarray(clip, dtype=np.int64)
            if time_s is None:
                t = self.rng.random(len(ids)) * latest_all[c]
            else:
                t = np.asarray(time_s, dtype=np.float64)
        if time_s is None and self.cfg.clip_start_share > 0:  # no draw when off: old runs resume bit for bit
            t = np.where(self.rng.random(len(ids)) < self.cfg.clip_start_share, 0.0, t)
        f = self.ref.frame(c, t)
        self.ref_offset_w[ids] = 0.0
        qpos = np.concatenate([f.root_pos_w, f.root_quat_wxyz, f.joint_pos], axis=1)
        rot = quat_to_rotmat(f.root_quat_wxyz)
        ang_b = np.einsum("nji,nj->ni", rot, f.root_ang_vel_w)
        qvel = np.concatenate([f.root_lin_vel_w, ang_b, f.joint_vel], axis=1)
        self.sim.reset(ids, qpos=qpos, qvel=qvel)
        self.clip[ids], self.time_s[ids], self.episode_time_s[ids] = c, t, 0.0
        self.last_action[ids] = 0.0
        self.last_residual[ids] = 0.0
        self.stance_time_s[ids] = 0.0
        self.episode_keypoint_reward[ids] = 0.0
        self.episode_steps[ids] = 0
        for v in self.episode_sums.values():
            v[ids] = 0.0

    # -- observation -------------------------------------------------------------------------
    def reference_obs(self) -> np.ndarray:
        """s_ref (N, 141): future keypoints in the current base frame, and the upper-body commands."""
        sim = self.sim
        rot = sim.rot_wb
        frames = [self.ref.keypoints_at(self.clip, self.time_s + dt) for dt in REFERENCE_OFFSETS_S]
        keypoint_pos_w = np.stack(frames, axis=1) + self.ref_offset_w[:, None, None, :]  # (N, 6, 7, 3)
        rel = keypoint_pos_w - sim.base_pos_w[:, None, None, :]
        keypoint_pos_b = np.einsum("nji,nfkj->nfki", rot, rel)
        now = self.ref.frame(self.clip, self.time_s)
        cmd = now.joint_pos[:, self.command_index] - self.home[self.command_index]
        parts = [keypoint_pos_b.reshape(self.num_envs, -1), cmd]
        if self.cfg.observation == "tracker":
            nxt = self.ref.frame(self.clip, self.time_s + self.dt_s)
            anchor_b = np.einsum("nji,nj->ni", rot, nxt.root_pos_w + self.ref_offset_w - sim.base_pos_w)
            rel_rot = np.einsum("nji,njk->nik", rot, quat_to_rotmat(nxt.root_quat_wxyz))
            rot6d = rel_rot[:, :, :2].transpose(0, 2, 1).reshape(self.num_envs, 6)  # column x, then column y
            parts += [nxt.joint_pos - self.home, nxt.joint_vel, anchor_b, rot6d]
        return np.concatenate(parts, axis=1)

    def observation(self) -> np.ndarray:
        """Teacher observation [s_t | s_ref]: (N, 316) for the paper's set, (N, 379) for ``tracker``."""
        return np.concatenate([self.sim.teacher_state(), self.reference_obs()], axis=1).astype(np.float32)

    # -- step --------------------------------------------------------------------------------
    def next_reference_joint_pos(self) -> np.ndarray:
        """(N, 27) reference joint angles of the next control step: what residual actions add to."""
        return self.ref.frame(self.clip, self.time_s + self.dt_s).joint_pos

    def targets_from_action(self, action: np.ndarray) -> np.ndarray:
        """Absolute PD targets of a residual action (what the environment applies and students imitate)."""
        targets = self.next_reference_joint_pos() + self.action_scale * action
        return np.clip(targets, self.joint_lo, self.joint_hi)

    def step(self, action: np.ndarray) -> StepResult:
        """Apply residual actions (N, 27), return observation, reward, terminations and log."""
        reference = self.next_reference_joint_pos()  # looked up once per step, not again in step_targets
        targets = np.clip(reference + self.action_scale * np.asarray(action, dtype=np.float64),
                          self.joint_lo, self.joint_hi)
        return self.step_targets(targets, reference)

    def step_targets(self, targets: np.ndarray, reference_joint_pos: np.ndarray | None = None) -> StepResult:
        """Apply absolute PD targets (N, 27) (e.g. a student's), then as :meth:`step`
        (``reference_joint_pos``: the next reference angles, when the caller already has them)."""
        targets = np.clip(np.asarray(targets, dtype=np.float64), self.joint_lo, self.joint_hi)
        applied = targets - self.home
        reference = self.next_reference_joint_pos() if reference_joint_pos is None else reference_joint_pos
        residual = (targets - reference) / self.action_scale
        info = self.sim.step(targets)
        self.time_s += self.dt_s
        self.episode_time_s += self.dt_s
        self.env_steps_total += self.num_envs
        ref = self.ref.frame(self.clip, self.time_s)
        ref_contact, ref_foot_vel = self.ref.foot_state(self.clip, self.time_s)
        self.stance_time_s = rewards.update_stance_time(self.stance_time_s, self.sim.foot_contact_force, self.dt_s)
        inputs = terms.StepInputs(self, self.sim, ref, self.ref_offset_w, ref_contact, ref_foot_vel, residual,
                               self.last_residual, applied, self.last_action, self.stance_time_s, info.failed)
        log: dict[str, float] = {}
        terminated = np.zeros(self.num_envs, dtype=bool)
        for name, term in self.termination_terms.items():
            hit = term(inputs, self.cfg)
            log[f"Termination/{name}"] = float(np.mean(hit))
            if self.cfg.terminate or name == "sim_failure":
                terminated |= hit
        inputs.terminated = terminated
        time_out = ~terminated & ((self.time_s >= self.ref.duration_s[self.clip])
                                  | (self.episode_time_s >= self.cfg.episode_length_s))

        reward = np.zeros(self.num_envs)
        ramp = self.regulariser_scale
        values: dict[str, np.ndarray] = {}
        for name, term in self.reward_terms.items():
            values[name] = value = term.func(inputs)
            reward += self.weights[name] * (ramp if term.regulariser else 1.0) * value
            self.episode_sums[name] += value
            log[f"Reward/{name}"] = float(np.mean(value))
        # rewards are per control step; scale by dt so returns do not depend on the control rate
        reward *= self.dt_s
        self.last_action = applied
        self.last_residual = residual
        # the curriculum's tracking criterion: the preset's keypoint kernel
        self.episode_keypoint_reward += values["keypoint_tracking" if "keypoint_tracking" in values else "body_pos"]
        self.episode_steps += 1

        done = terminated | time_out
        done_ids = np.flatnonzero(done)
        log.update(self._finish_episodes(done_ids, terminated))
        log["Task/mean_keypoint_err_m"] = float(np.linalg.norm(self.sim.keypoint_pos_w - inputs.ref_keypoint_pos_w,
                                                               axis=-1).mean())
        log["Task/regulariser_scale"] = ramp
        log["Task/sim_failures_total"] = float(info.failures_total)
        if self.cfg.auto_reset:
            self.reset(done_ids)
        return StepResult(obs=self.observation(), reward=reward, terminated=terminated,
                          time_out=time_out, log=log)

    def _finish_episodes(self, ids: np.ndarray, terminated: np.ndarray) -> dict[str, float]:
        out: dict[str, float] = {"Curriculum/level": self.level}
        if len(ids) == 0:
            return out
        if self.sampler is not None:
            self.sampler.record(self.clip[ids], self.time_s[ids], terminated[ids])
        for w in ids:
            if self.ref.difficulty[self.clip[w]] == "easy" or self.level > 0:
                steps = max(int(self.episode_steps[w]), 1)
                self._window.append((not bool(terminated[w]), float(self.episode_keypoint_reward[w]) / steps))
        out["Episode/termination_rate"] = float(np.mean(terminated[ids]))
        out["Episode/length_s"] = float(np.mean(self.episode_time_s[ids]))
        if self.cfg.curriculum and len(self._window) >= self.cfg.curriculum_window:
            success = float(np.mean([s for s, _ in self._window]))
            keypoint_reward = float(np.mean([k for _, k in self._window]))
            out["Curriculum/success_rate"], out["Curriculum/keypoint_reward"] = success, keypoint_reward
            if success >= 0.8 and keypoint_reward >= 0.6 and len(self.hard):
                self.level = min(self.level + self.cfg.curriculum_step, self.cfg.curriculum_max_level)
            self._window.clear()
        return out

    # -- exact resume ------------------------------------------------------------------------
    def get_state(self) -> tuple[dict[str, np.ndarray], str]:
        """Everything that evolves during training: arrays, plus JSON for RNG states and scalars."""
        arrays = {"clip": self.clip, "time_s": self.time_s, "episode_time_s": self.episode_time_s,
                  "ref_offset_w": self.ref_offset_w,
                  "last_action": self.last_action, "stance_time_s": self.stance_time_s,
                  "episode_kp_reward": self.episode_keypoint_reward, "episode_steps": self.episode_steps,
                  "last_residual": self.last_residual}
        if self.sampler is not None:
            arrays["sampler_failures"] = self.sampler.get_state()
        arrays.update({f"sum_{k}": v for k, v in self.episode_sums.items()})
        sim_arrays, sim_json = self.sim.get_state()
        arrays.update({f"sim_{k}": v for k, v in sim_arrays.items()})
        meta = {"level": self.level, "window": self._window, "rng": self.rng.bit_generator.state,
                "sim": json.loads(sim_json), "env_steps_total": self.env_steps_total}
        return {k: np.array(v, copy=True) for k, v in arrays.items()}, json.dumps(meta)

    def set_state(self, arrays: dict[str, np.ndarray], meta_json: str) -> None:
        """Restore what :meth:`get_state` returned (same config and clips)."""
        meta = json.loads(meta_json)
        for k in ("clip", "time_s", "episode_time_s", "ref_offset_w", "last_action", "stance_time_s",
                  "episode_kp_reward", "episode_steps"):
            # states saved before the relative-tracking offset existed had it at zero
            getattr(self, _STATE_ATTRIBUTES.get(k, k))[...] = arrays[k] if k in arrays or k != "ref_offset_w" else 0.0
        # states written before the tracker preset had no residual history (it is zero at a reset)
        self.last_residual[...] = arrays.get("last_residual", 0.0)
        if self.sampler is not None:
            self.sampler.set_state(np.asarray(arrays["sampler_failures"]))
        self.env_steps_total = int(meta.get("env_steps_total", 0))
        for k, v in self.episode_sums.items():
            v[...] = arrays[f"sum_{k}"]
        self.level = float(meta["level"])
        self._window = [tuple(x) for x in meta["window"]]  # type: ignore[misc]
        self.rng.bit_generator.state = meta["rng"]
        self.sim.set_state({k[4:]: v for k, v in arrays.items() if k.startswith("sim_")}, json.dumps(meta["sim"]))

    def close(self) -> None:
        """Stop the simulator's threads."""
        self.sim.close()
