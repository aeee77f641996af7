"""``lwbc train teacher``: resolve the motions, build the trainer, train with checkpoints and resume."""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Callable
from pathlib import Path

from lwbc.errors import LwbcError

log = logging.getLogger(__name__)


def _cache_root() -> Path:
    return Path(os.environ.get("LWBC_CACHE", Path.home() / ".cache" / "lwbc")) / "motions"


def _code_digest(digest: object) -> None:
    """Every module of the motion stage (loaders, generator, solver, foot locking, checks): a
    change to any of them can change a retargeted clip, so it rebuilds the cached libraries."""
    import lwbc.motion

    for module in sorted(Path(lwbc.motion.__file__).parent.glob("*.py")):
        digest.update(module.name.encode())  # type: ignore[attr-defined]
        digest.update(module.read_bytes())  # type: ignore[attr-defined]


def builtin_library_path() -> Path:
    """Cache location of the retargeted built-in library, keyed by a hash of the generated
    motions and of the retargeting code, so any change to either rebuilds it."""
    from lwbc.motion import builtin

    digest = hashlib.sha256()
    for motion in builtin.builtin_motions():
        digest.update(motion.name.encode())
        digest.update(motion.joints_w.tobytes())
    _code_digest(digest)
    return _cache_root() / f"builtin-g1-27dof-{digest.hexdigest()[:12]}.npz"


def bvh_library_path(folder: Path) -> Path:
    """Cache location of a retargeted BVH folder, keyed by its files' bytes (clips, manifest) and the code."""
    digest = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.is_file() and f.suffix.lower() in (".bvh", ".json"):
            digest.update(f.relative_to(folder).as_posix().encode())
            digest.update(f.read_bytes())
    _code_digest(digest)
    from lwbc.motion.capture import CAPTURE_VERSION

    return _cache_root() / f"bvh-{folder.name}-g1-27dof-capture{CAPTURE_VERSION}-{digest.hexdigest()[:12]}.npz"


def _build_cached(path: Path, what: str, load: Callable[[], list], build_config: dict | None = None) -> Path:
    if not path.is_file():
        from lwbc.motion.build import build_motion_library

        log.info(f"retargeting {what} once (cached at {path}) ...")
        # each clip's line (and why it was skipped) in the progress log
        library, _ = build_motion_library(load(), build_config=build_config)
        if library is None:
            raise LwbcError(f"{what}: no clip could be retargeted")
        path.parent.mkdir(parents=True, exist_ok=True)
        library.save(path)
    return path


def _bvh_folder_motions(folder: Path) -> list:
    from lwbc.motion.build import load_source

    manifest = folder / "manifest.json"
    source = folder / "bvh" if (folder / "bvh").is_dir() else folder
    motions, failures = load_source("bvh", str(source), str(manifest) if manifest.is_file() else None)
    for f in failures:
        log.warning(f"lwbc: skipped {f.clip} ({f.stage} failed): {f.error}")
    return motions


def feasible_clips(library, part: str) -> list:
    """The clips of ``library`` its feasibility check passed; each one left out is named on stderr
    with the thresholds it breaks (as ``lwbc motion build --strict`` leaves them out)."""
    kept = []
    for clip in library.clips:
        if clip.check.get("feasible", True):
            kept.append(clip)
        else:
            log.warning(f"lwbc: {part}: left out infeasible clip {clip.name}: "
                        f"{'; '.join(clip.check.get('failed', []))}")
    if not kept:
        raise LwbcError(f"{part}: none of the {len(library.clips)} clips is feasible (each reason above)")
    return kept


MOTIONS_HELP = ("motion libraries, comma-separated: 'builtin', a file written by `lwbc motion build`, or "
                "'bvh:DIR' (a BVH folder with an optional manifest.json beside its clips or its bvh/ folder, "
                "retargeted once and cached; clips that fail the feasibility check are left out, each named "
                "on stderr), e.g. builtin,bvh:../shared/data/cmu")


def resolve_motions(motions: str) -> tuple[list, str]:
    """Clips of one or more motion libraries (see :data:`MOTIONS_HELP`) and an id naming them."""
    from lwbc.motion.library import load_motion_library

    clips: list = []
    ids: list[str] = []
    for part in [p.strip() for p in motions.split(",") if p.strip()] or [motions]:
        if part == "builtin":
            path, ident = _build_cached(builtin_library_path(), "the built-in library",
                                        lambda: __import__("lwbc.motion.builtin", fromlist=["x"]).builtin_motions()), "builtin"
        elif part.startswith("bvh:"):
            folder = Path(part[4:])
            if not folder.is_dir():
                raise LwbcError(f"{part}: no such BVH folder")
            from lwbc.motion.capture import CAPTURE_VERSION

            path = _build_cached(bvh_library_path(folder), f"the BVH clips of {folder}",
                                 lambda folder=folder: _bvh_folder_motions(folder), {"capture_version": CAPTURE_VERSION})
            ident = f"bvh:{folder.name}@capture{CAPTURE_VERSION}"
        else:
            path, ident = Path(part), part
            if not path.exists():
                raise LwbcError(f"{part}: no such motion library (give a file written by `lwbc motion build`, "
                                "'builtin' or 'bvh:DIR')")
        library = load_motion_library(path)
        if library.num_dof != 27:
            raise LwbcError(f"{part}: the teacher tracks the 27-DoF G1, this library has {library.num_dof} DoF")
        version = library.build_config.get("generator_version") if isinstance(library.build_config, dict) else None
        if version is None:  # the built-in library records its generator's version per clip
            versions = {c.source.get("generator_version") for c in library.clips if isinstance(c.source, dict)}
            version = versions.pop() if len(versions) == 1 else None
        ids.append(ident if version is None or "@" in ident else f"{ident}@{version}")
        # a reference no robot can perform teaches nothing and fails every evaluation: captured
        # clips the check rejects stay out of training and evaluation
        clips.extend(feasible_clips(library, part) if part.startswith("bvh:") else library.clips)
    names = [c.name for c in clips]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise LwbcError(f"{motions}: clip names occur in more than one library: {', '.join(duplicates)}")
    return clips, ",".join(ids)


def train_with_resume(trainer, resume: bool, iterations: int, checkpoint_path: Path,
                      init_from: str | None = None, cpu_budget_s: float | None = None) -> tuple[list[dict], Path]:
    """Shared driver of the train commands: refuse to overwrite a run, resume one on request,
    train to ``iterations`` in total, export the inference checkpoint, release the simulator.

    ``trainer`` is a teacher or student trainer (``latest_checkpoint``, ``load``, ``train``,
    ``export_policy``, ``close``, ``iteration``, ``out_dir``). ``init_from`` warm-starts a new
    run from another run's training state (``trainer.warm_start``); a resumed run ignores it."""
    try:
        latest = trainer.latest_checkpoint()
        if resume and latest is None:
            raise LwbcError(f"--resume: {trainer.out_dir} holds no training state (no checkpoints/latest.txt); "
                            "leave out --resume to start a new run there")
        if resume and latest is not None:
            trainer.load(latest)
            log.info(f"resumed from {latest} at iteration {trainer.iteration}")
        elif latest is not None and not resume:
            raise LwbcError(f"{trainer.out_dir} already holds a run (latest {latest.name}); "
                            "pass --resume or a new --out")
        elif init_from is not None:
            from lwbc.train.states import resolve_init_from

            source = resolve_init_from(init_from)
            trainer.warm_start(source)
            log.info(f"warm-started from {source} at iteration {trainer.iteration}")
        history = trainer.train(iterations) if cpu_budget_s is None else trainer.train(iterations,
                                                                                        cpu_budget_s=cpu_budget_s)
        return history, trainer.export_policy(checkpoint_path)
    finally:
        trainer.close()


def teacher_task_overrides(preset: str, penalty_ramp_env_steps: float | None = None,
                           reward_weights: dict[str, float] | None = None,
                           max_anchor_drift_m: float | None = None) -> dict:
    """The task fields the teacher's command line replaces, checked before anything loads: the
    regularisers' phase-in, reward weights by term name (an unknown name lists the preset's terms)
    and the anchor-drift termination."""
    overrides: dict = {}
    if penalty_ramp_env_steps is not None:
        if penalty_ramp_env_steps < 0:
            raise LwbcError(f"--penalty-ramp-env-steps must be >= 0, got {penalty_ramp_env_steps}")
        overrides["penalty_ramp_env_steps"] = float(penalty_ramp_env_steps)
    if reward_weights:
        from lwbc.tasks.terms import reward_table

        table = reward_table(preset)
        unknown = sorted(set(reward_weights) - set(table))
        if unknown:
            raise LwbcError(f"--reward-weight: no reward term {', '.join(unknown)} in preset {preset!r}; "
                            f"valid: {', '.join(table)}")
        bad = {k: v for k, v in reward_weights.items() if not math.isfinite(v)}
        if bad:
            raise LwbcError(f"--reward-weight: weights must be finite, got {bad}")
        overrides["reward_weights"] = tuple((name, float(reward_weights.get(name, term.weight)))
                                            for name, term in table.items())
    if max_anchor_drift_m is not None:
        if not max_anchor_drift_m > 0:
            raise LwbcError(f"--max-anchor-drift-m must be positive, got {max_anchor_drift_m}")
        overrides["max_anchor_drift_m"] = float(max_anchor_drift_m)
    return overrides


def train_teacher(motions: str, out: str, iterations: int, resume: bool, num_envs: int | None, seed: int,
                  save_interval: int, no_randomization: bool = False, init_from: str | None = None,
                  ppo_overrides: dict | None = None, preset: str = "paper",
                  cpu_minutes: float | None = None, penalty_ramp_env_steps: float | None = None,
                  reward_weights: dict[str, float] | None = None,
                  max_anchor_drift_m: float | None = None) -> dict | None:
    """Train (or continue training) the PPO teacher; returns the run's result (None on the ranks
    other than 0 of a torchrun job, which report nothing).

    ``ppo_overrides`` replaces fields of the PPO configuration (entropy_coef, num_learning_epochs,
    num_mini_batches, learning_rate), typically together with ``init_from``; ``penalty_ramp_env_steps`` the env
    steps over which the regularisers rise from 10 % to full weight (0: full from the start);
    ``reward_weights`` replaces weights of the preset's reward terms by name and
    ``max_anchor_drift_m`` its anchor-drift termination (:func:`teacher_task_overrides`)."""
    task_overrides = teacher_task_overrides(preset, penalty_ramp_env_steps, reward_weights, max_anchor_drift_m)
    if iterations < 1:
        raise LwbcError(f"--iterations must be at least 1, got {iterations}")
    for name, value in (ppo_overrides or {}).items():
        if name == "learning_rate":
            if not value > 0:
                raise LwbcError(f"--learning-rate must be positive, got {value}")
        elif value < (0 if name == "entropy_coef" else 1):
            raise LwbcError(f"{name} must be {'>= 0' if name == 'entropy_coef' else 'at least 1'}, got {value}")
    if cpu_minutes is not None and not cpu_minutes > 0:
        raise LwbcError(f"--cpu-minutes must be positive, got {cpu_minutes}")
    from lwbc.outputs import check_output_dir

    check_output_dir(out, "--out", inputs=[init_from, *motions.split(",")])
    if num_envs is not None and num_envs < 1:
        raise LwbcError(f"--envs must be at least 1, got {num_envs}")
    from lwbc.train.states import check_run_folder, resolve_init_from

    check_run_folder(out, resume)  # these before rsl-rl loads (seconds) and before anything is written
    if init_from is not None and not resume:
        resolve_init_from(init_from)
    from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg

    clips, motions_id = resolve_motions(motions)
    cfg = make_teacher_train_cfg(num_envs=num_envs or (256 if preset == "tracker" else 64), seed=seed,
                                 randomize=not no_randomization, preset=preset,
                                 save_interval=save_interval, iterations=iterations,
                                 task_overrides=task_overrides,
                                 **(ppo_overrides or {}))
    out_dir = Path(out)
    trainer = TeacherTrainer(cfg, clips, out_dir, motions_id)
    history, ckpt = train_with_resume(trainer, resume, iterations, out_dir / "teacher.pt", init_from=init_from,
                                      cpu_budget_s=None if cpu_minutes is None else 60.0 * cpu_minutes)
    if not trainer.dist.is_main:  # torchrun: rank 0 reports the result
        return None
    last = history[-1] if history else {}
    result = {"iterations": trainer.iteration, "checkpoint": str(ckpt),
              "keypoint_tracking": last.get("Reward/keypoint_tracking", last.get("Reward/body_pos")),
              "steps_per_s": last.get("steps_per_s"), "cpu_s_total": last.get("cpu_s_total")}
    return result
