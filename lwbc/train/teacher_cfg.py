"""The PPO teacher's training configuration: presets, rsl-rl's runner settings, its JSON form (stored
in every training state) and the upgrade that lets older states resume."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from lwbc.tasks.tracking import TaskCfg, make_task_cfg

TRAIN_STATE_VERSION = 2
READABLE_TRAIN_STATE_VERSIONS = (1, 2)
"""Version 2 stores the per-iteration log compressed (:func:`lwbc.train.states.pack_history`);
version-1 states (plain JSON log) still load and resume."""


@dataclass(frozen=True)
class TeacherTrainCfg:
    """PPO and run settings of the teacher."""

    task: TaskCfg = field(default_factory=make_task_cfg)
    iterations: int = 1000
    num_steps_per_env: int = 24
    save_interval: int = 25
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    init_noise_std: float = 0.5
    learning_rate: float = 1e-3
    num_learning_epochs: int = 3
    num_mini_batches: int = 2
    """3 epochs of 2 mini-batches: on 2 CPU cores the update dominates an iteration, and the shipped
    teacher's second stage learned as fast per iteration as 5 x 4 did, in about 60 % of the time."""
    entropy_coef: float = 0.001
    """Small: at 0.005 the policy's action noise grew again after iteration ~2000 (entropy 17.0 -> 17.9)."""
    gamma: float = 0.99
    lam: float = 0.95
    desired_kl: float = 0.01
    symmetry: bool = True
    lambda_sym: float = 1.0
    """Weight of the mirror loss (the paper's lambda_sym)."""
    symmetry_augmentation: bool = True
    torch_threads: int = 0
    """Threads for PPO's updates; 0 uses every core (the simulator is idle during updates, and
    measured on 2 cores the update is about three quarters of an iteration on one thread)."""
    collect_torch_threads: int = 0
    """Threads for the policy's forward passes while collecting; 0 keeps ``torch_threads``. One
    thread leaves the cores to MuJoCo's pool: with two, torch and the pool contend."""
    schedule: str = "adaptive"
    """rsl-rl's learning-rate schedule: ``adaptive`` (on ``desired_kl``) or ``fixed``."""
    std_range: tuple[float, float] = (1e-6, 1e6)
    """Clamp of the action noise std (rsl-rl's ``std_range``), so exploration cannot run away."""


def make_teacher_train_cfg(num_envs: int = 64, seed: int = 0, randomize: bool = True, preset: str = "paper",
                           task_overrides: dict | None = None, **overrides: object) -> TeacherTrainCfg:
    """Teacher configuration for this CPU machine: the paper's MDP (``paper``) or the ``tracker``
    preset (its task, 8 steps per world and update, fixed learning rate 3e-4, 3 x 4 updates,
    initial std 1.0 clamped to [0.05, 1.2], torch on one thread while collecting).
    ``task_overrides`` replace fields of the preset's task (``TaskCfg``)."""
    if preset == "tracker" and num_envs == 64:
        num_envs = 256
    task = make_task_cfg(num_envs=num_envs, seed=seed, randomize=randomize, preset=preset, **(task_overrides or {}))
    base: dict[str, object] = {}
    if preset == "tracker":
        base = dict(num_steps_per_env=8, init_noise_std=1.0, learning_rate=3e-4, schedule="fixed",
                    num_learning_epochs=3, num_mini_batches=4, entropy_coef=0.001, std_range=(0.05, 1.2),
                    collect_torch_threads=1)
    return TeacherTrainCfg(task=task, **{**base, **overrides})  # type: ignore[arg-type]


def runner_cfg(cfg: TeacherTrainCfg) -> dict:
    """The rsl-rl runner configuration dict."""
    symmetry = None
    if cfg.symmetry:
        symmetry = {"data_augmentation_func": "lwbc.train.vecenv:mirror_augmentation",
                    "use_data_augmentation": cfg.symmetry_augmentation,
                    "use_mirror_loss": True, "mirror_loss_coeff": cfg.lambda_sym}
    model = {"class_name": "rsl_rl.models:MLPModel", "hidden_dims": list(cfg.hidden_dims),
             "activation": "elu", "obs_normalization": True}
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": "rsl_rl.algorithms:PPO", "learning_rate": cfg.learning_rate,
            "num_learning_epochs": cfg.num_learning_epochs, "num_mini_batches": cfg.num_mini_batches,
            "entropy_coef": cfg.entropy_coef, "gamma": cfg.gamma, "lam": cfg.lam,
            "desired_kl": cfg.desired_kl, "schedule": cfg.schedule, "max_grad_norm": 1.0,
            "symmetry_cfg": symmetry,
        },
        "actor": {**model, "distribution_cfg": {"class_name": "rsl_rl.modules:GaussianDistribution",
                                                "init_std": cfg.init_noise_std,
                                                "std_range": list(cfg.std_range)}},
        "critic": dict(model),
        "logger": "tensorboard",
        "check_for_nan": True,
    }


def cfg_to_json(cfg: TeacherTrainCfg) -> dict:
    """JSON-ready view of the configuration (stored in every checkpoint)."""
    d = asdict(cfg)
    d["task"]["randomization"]["terms"] = sorted(d["task"]["randomization"]["terms"])
    return json.loads(json.dumps(d, default=list))


def _learning_config(config: dict) -> dict:
    """The configuration minus what may change on resume without changing the learning: the total
    number of iterations (a run can be extended), the checkpoint interval and the thread counts
    (the simulator gives the same trajectories for any thread count; a run moves between machines)."""
    out = {k: v for k, v in config.items()
           if k not in ("iterations", "save_interval", "torch_threads", "collect_torch_threads")}
    if isinstance(out.get("task"), dict):
        out["task"] = {k: v for k, v in out["task"].items() if k != "threads"}
    return out


def upgrade_config(saved: dict, defaults: dict) -> dict:
    """A saved configuration with the fields added since it was written filled in from ``defaults``
    (the values that reproduce the old behaviour), so older training states keep resuming."""
    out = dict(saved)
    for key, value in defaults.items():
        if key not in out:
            out[key] = value
        elif isinstance(value, dict) and isinstance(out[key], dict):
            out[key] = upgrade_config(out[key], value)
    return out


LEGACY_DEFAULTS: dict = {}
"""Filled lazily: the JSON of the default (paper) configuration, whose new fields keep the old behaviour."""


def _upgraded(saved: dict) -> dict:
    if not LEGACY_DEFAULTS:
        LEGACY_DEFAULTS.update(cfg_to_json(TeacherTrainCfg()))
    out = upgrade_config(saved, LEGACY_DEFAULTS)
    task = out.get("task")
    if isinstance(task, dict) and isinstance(task.get("reward_weights"), list):
        from lwbc.tasks.terms import ADDED_REWARD_TERMS

        have = {name for name, _ in task["reward_weights"]}
        added = [[name, weight] for name, weight in ADDED_REWARD_TERMS.get(task.get("preset", ""), {}).items()
                 if name not in have]
        if added:
            out["task"] = {**task, "reward_weights": [*task["reward_weights"], *added]}
    return out


def _tupled(value: object) -> object:
    """JSON lists back as the tuples the frozen configuration holds."""
    return tuple(_tupled(v) for v in value) if isinstance(value, list) else value


def cfg_from_json(saved: dict, source: str = "training state") -> TeacherTrainCfg:
    """Inverse of :func:`cfg_to_json` for a stored configuration of any version (older ones are
    upgraded first); an unknown field is named with the valid ones."""
    from dataclasses import fields

    from lwbc.errors import LwbcError, choices_message
    from lwbc.sim.randomization import randomization_cfg_from_dict

    data = _upgraded(saved)
    task = dict(data["task"])
    randomization = randomization_cfg_from_dict(task.pop("randomization"), source)
    for cls, given in ((TaskCfg, task), (TeacherTrainCfg, data)):
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(given) - set(valid))
        if unknown:
            raise LwbcError(f"{source}: " + choices_message(f"{cls.__name__} field", unknown[0], valid))
    task_cfg = TaskCfg(randomization=randomization, **{k: _tupled(v) for k, v in task.items()})
    return TeacherTrainCfg(task=task_cfg, **{k: _tupled(v) for k, v in data.items() if k != "task"})
