"""rsl-rl ``VecEnv`` adapter over the tracking task, and the symmetry augmentation function."""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from lwbc.tasks.mirror import action_mirror, teacher_obs_mirror
from lwbc.tasks.tracking import TrackingTask


class TrackingVecEnv(VecEnv):
    """Exposes a :class:`TrackingTask` with torch tensors: one observation group ``policy``
    (the teacher observation), used by both actor and critic."""

    def __init__(self, task: TrackingTask) -> None:
        self.task = task
        self.num_envs = task.num_envs
        self.num_actions = task.num_actions
        self.max_episode_length = int(round(task.cfg.episode_length_s / task.dt_s))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.device = "cpu"
        self.cfg = {"task": "tracking", "num_envs": self.num_envs}
        self._obs = torch.from_numpy(task.observation())

    def get_observations(self) -> TensorDict:
        """Current observations as a TensorDict with group ``policy``."""
        return TensorDict({"policy": self._obs}, batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step the task with (N, 27) residual actions."""
        result = self.task.step(actions.detach().cpu().numpy().astype(np.float64))
        self._obs = torch.from_numpy(result.obs)
        done = result.terminated | result.time_out
        self.episode_length_buf += 1
        self.episode_length_buf[torch.from_numpy(done)] = 0
        extras = {"time_outs": torch.from_numpy(result.time_out), "log": {f"/{k}": v for k, v in result.log.items()}}
        return (self.get_observations(), torch.from_numpy(result.reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.int64)), extras)

    def close(self) -> None:
        """Release the simulator."""
        self.task.close()


_OBS_MIRRORS = {len(perm): (perm, sign) for perm, sign in (teacher_obs_mirror(o) for o in ("paper", "tracker"))}
"""Mirror map of each teacher observation set, by its width (316 paper, 379 tracker)."""
_ACT_PERM, _ACT_SIGN = action_mirror()


def mirror_augmentation(env: VecEnv | None = None, obs: TensorDict | None = None,
                        actions: torch.Tensor | None = None) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl-rl symmetry function: returns [original; mirrored] observations and actions."""
    out_obs = None
    if obs is not None:
        obs_perm, obs_sign = _OBS_MIRRORS[obs["policy"].shape[-1]]
        perm = torch.as_tensor(obs_perm)
        sign = torch.as_tensor(obs_sign, dtype=obs["policy"].dtype)
        groups = {k: torch.cat([v, v[..., perm] * sign], dim=0) for k, v in obs.items()}
        out_obs = TensorDict(groups, batch_size=[obs.batch_size[0] * 2])
    out_act = None
    if actions is not None:
        perm = torch.as_tensor(_ACT_PERM)
        sign = torch.as_tensor(_ACT_SIGN, dtype=actions.dtype)
        out_act = torch.cat([actions, actions[..., perm] * sign], dim=0)
    return out_obs, out_act
