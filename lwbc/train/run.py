"""``lwbc train teacher``: resolve the motions, build the trainer, train with checkpoints."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from lwbc.errors import LwbcError


def builtin_library_path() -> Path:
    """Cache location of the retargeted built-in library, keyed by a hash of the generated
    motions and of the retargeting code, so any change to either rebuilds it."""
    import hashlib

    from lwbc.motion import build, builtin, retarget, scaling

    digest = hashlib.sha256()
    for motion in builtin.builtin_motions():
        digest.update(motion.name.encode())
        digest.update(motion.joints_w.tobytes())
    for module in (build, retarget, scaling):
        digest.update(Path(module.__file__).read_bytes())
    root = Path(os.environ.get("LWBC_CACHE", Path.home() / ".cache" / "lwbc"))
    return root / "motions" / f"builtin-g1-27dof-{digest.hexdigest()[:12]}.npz"


def resolve_motions(motions: str) -> tuple[list, str]:
    """Clips of a motion library file, or of the built-in library (retargeted once and cached)."""
    from lwbc.motion.library import load_motion_library

    if motions == "builtin":
        path = builtin_library_path()
        if not path.is_file():
            from lwbc.motion.build import build_motion_library
            from lwbc.motion.builtin import builtin_motions

            print(f"retargeting the built-in library once (cached at {path}) ...", file=sys.stderr)
            library, failures = build_motion_library(builtin_motions())
            for failure in failures:
                print(f"warning: {failure}", file=sys.stderr)
            path.parent.mkdir(parents=True, exist_ok=True)
            library.save(path)
        return list(load_motion_library(path).clips), "builtin"
    path = Path(motions)
    if not path.exists():
        raise LwbcError(f"{motions}: no such motion library (give a file written by `lwbc motion build` or 'builtin')")
    library = load_motion_library(path)
    if library.num_dof != 27:
        raise LwbcError(f"{motions}: the teacher tracks the 27-DoF G1, this library has {library.num_dof} DoF")
    return list(library.clips), str(path)


def emit_result(result: dict, as_json: bool) -> int:
    """Print a train command's result: one JSON line with ``--json``, indented JSON otherwise."""
    if as_json:
        from lwbc.cli import print_json

        print_json(result)
    else:
        print(json.dumps(result, indent=2))
    return 0


def train_with_resume(trainer, resume: bool, iterations: int, checkpoint_path: Path,
                      init_from: str | None = None) -> tuple[list[dict], Path]:
    """Shared driver of the train commands: refuse to overwrite a run, resume one on request,
    train to ``iterations`` in total, export the inference checkpoint, release the simulator.

    ``trainer`` is a teacher or student trainer (``latest_checkpoint``, ``load``, ``train``,
    ``export_policy``, ``close``, ``iteration``, ``out_dir``). ``init_from`` warm-starts a new
    run from another run's training state (``trainer.warm_start``); a resumed run ignores it."""
    try:
        latest = trainer.latest_checkpoint()
        if resume and latest is not None:
            trainer.load(latest)
            print(f"resumed from {latest} at iteration {trainer.iteration}", file=sys.stderr)
        elif latest is not None and not resume:
            raise LwbcError(f"{trainer.out_dir} already holds a run (latest {latest.name}); "
                            "pass --resume or a new --out")
        elif init_from is not None:
            from lwbc.train.states import latest_state

            source = Path(init_from)
            if source.is_dir():
                newest = latest_state(source)
                if newest is None:
                    raise LwbcError(f"--init-from {source}: no training state in it (no checkpoints/latest.txt)")
                source = newest
            if not source.is_file():
                raise LwbcError(f"--init-from {source}: no such training state")
            trainer.warm_start(source)
            print(f"warm-started from {source} at iteration {trainer.iteration}", file=sys.stderr)
        history = trainer.train(iterations)
        return history, trainer.export_policy(checkpoint_path)
    finally:
        trainer.close()


def run_train_teacher(motions: str, out: str, iterations: int, resume: bool, num_envs: int, seed: int,
                      save_interval: int, no_randomization: bool = False, as_json: bool = False,
                      init_from: str | None = None, ppo_overrides: dict | None = None) -> int:
    """Train (or continue training) the PPO teacher; returns the process exit status.

    ``ppo_overrides`` replaces fields of the PPO configuration (entropy_coef, num_learning_epochs,
    num_mini_batches), typically together with ``init_from``."""
    from lwbc.train.teacher import TeacherTrainer, make_teacher_train_cfg

    if iterations < 1:
        raise LwbcError(f"--iterations must be at least 1, got {iterations}")
    for name, value in (ppo_overrides or {}).items():
        if value < (0 if name == "entropy_coef" else 1):
            raise LwbcError(f"{name} must be {'>= 0' if name == 'entropy_coef' else 'at least 1'}, got {value}")
    clips, motions_id = resolve_motions(motions)
    cfg = make_teacher_train_cfg(num_envs=num_envs, seed=seed, randomize=not no_randomization,
                                 save_interval=save_interval, iterations=iterations, **(ppo_overrides or {}))
    out_dir = Path(out)
    trainer = TeacherTrainer(cfg, clips, out_dir, motions_id)
    history, ckpt = train_with_resume(trainer, resume, iterations, out_dir / "teacher.pt", init_from=init_from)
    last = history[-1] if history else {}
    result = {"iterations": trainer.iteration, "checkpoint": str(ckpt),
              "keypoint_tracking": last.get("Reward/keypoint_tracking"),
              "steps_per_s": last.get("steps_per_s")}
    return emit_result(result, as_json)
