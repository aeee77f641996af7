"""``lwbc train teacher`` (PPO, rsl-rl) and ``lwbc train student`` (DAgger into a CVAE / MLP student)."""

from __future__ import annotations

import argparse
from typing import Any

from lwbc.errors import LwbcError
from lwbc.train.run import MOTIONS_HELP


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand with its ``teacher`` and ``student`` actions."""
    from lwbc.cli.parser import OneLineParser

    p = sub.add_parser("train", help="train policies")
    tsub = p.add_subparsers(dest="train_command", required=True, metavar="WHAT", parser_class=OneLineParser)
    _register_teacher(tsub)
    _register_student(tsub)


def _register_teacher(tsub: argparse._SubParsersAction) -> None:
    t = tsub.add_parser("teacher", help="PPO motion-tracking teacher (rsl-rl) with checkpoints and exact resume")
    t.add_argument("--motions", default="builtin", help=MOTIONS_HELP)
    t.add_argument("--out", required=True, help="run folder (TensorBoard logs, checkpoints, teacher.pt)")
    t.add_argument("--preset", choices=("paper", "tracker"), default="paper",
                   help="tracking MDP and PPO settings: the paper's (default) or the tracker formulation")
    t.add_argument("--cpu-minutes", type=float, help="stop (and save) once the run has used this much CPU time in "
                   "total (all threads, over every resume): for A/B comparisons at equal compute")
    t.add_argument("--iterations", type=int, default=1000, help="total PPO iterations of the run")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    t.add_argument("--envs", type=int, default=None, help="parallel worlds (default 64 paper, 256 tracker)")
    t.add_argument("--seed", type=int, default=0, help="random seed")
    t.add_argument("--save-interval", type=int, default=25, help="iterations between checkpoints")
    t.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    t.add_argument("--init-from", help="start this run from another run's training state (its folder or a train_*.pt): "
                   "networks, optimiser, iteration count and history carry over; PPO settings may differ")
    t.add_argument("--entropy-coef", type=float, help="PPO entropy bonus (default 0.001)")
    t.add_argument("--learning-rate", type=float,
                   help="PPO's Adam step size (default 3e-4 tracker, fixed; 1e-3 paper, adapted on the KL); "
                        "with --init-from a fixed rate replaces the parent's")
    t.add_argument("--learning-epochs", type=int, help="PPO epochs per iteration (default 3)")
    t.add_argument("--mini-batches", type=int, help="PPO mini-batches per epoch (default 2 paper, 4 tracker)")
    t.add_argument("--torch-threads", type=int, help="threads for PPO's updates (default: every core; 1 is faster "
                   "when other work shares the cores)")
    t.add_argument("--penalty-ramp-env-steps", type=float,
                   help="env steps over which the effort and smoothness penalties rise from 10 %% to full weight "
                        "(tracker default 2e7; 0: full from the start); with --init-from the steps already taken count")
    t.add_argument("--reward-weight", action="append", default=[], metavar="NAME=WEIGHT",
                   help="replace one reward term's weight of the preset (repeatable; e.g. anchor_pos=1.0)")
    t.add_argument("--max-anchor-drift-m", type=float,
                   help="end an episode once the anchor is this far from its reference horizontally "
                        "(tracker default 0.5)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(handler=_train_teacher)


def _register_student(tsub: argparse._SubParsersAction) -> None:
    st = tsub.add_parser("student", help="DAgger distillation of a teacher into a text-conditioned CVAE / MLP student")
    st.add_argument("--teacher", required=True, help="teacher checkpoint (teacher.pt written by `lwbc train teacher`)")
    st.add_argument("--arch", default="cvae", choices=("cvae", "mlp"), help="student architecture")
    st.add_argument("--encoder", default="minilm", choices=("minilm", "clip", "hashing"), help="text encoder")
    st.add_argument("--preset", default="compact", choices=("paper", "compact"), help="width preset")
    st.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    st.add_argument("--out", required=True, help="run folder (TensorBoard logs, checkpoints, <arch>.pt)")
    st.add_argument("--iterations", type=int, default=1000, help="total DAgger iterations of the run")
    st.add_argument("--no-relative-tracking", action="store_true", help="track absolute positions (No-Rel ablation)")
    st.add_argument("--beta-start", type=float, default=None,
                    help="DAgger mixture: probability that the teacher acts in a world at a step at the start "
                         "(default 0: the student acts from the first iteration)")
    st.add_argument("--beta-iterations", type=int, default=None,
                    help="iterations over which --beta-start decays linearly to 0")
    st.add_argument("--buffer-rows", type=int, default=None,
                    help="rows of the DAgger experience buffer (default 16384; the paper 524288)")
    st.add_argument("--updates-per-iteration", type=int, default=None,
                    help="gradient steps per iteration on random batches of the buffer (default: one pass over it)")
    st.add_argument("--learning-rate", type=float, default=None, help="Adam step size (default 3e-4)")
    st.add_argument("--kl-weight", type=float, default=None, help="weight of the CVAE's KL term (default 1e-3)")
    st.add_argument("--randomization", choices=("teacher", "paper"), default="teacher",
                    help="domain randomisation and pushes of the distillation: the teacher's training record "
                         "(default, as the paper does) or the paper's default (one push every 10-15 s)")
    st.add_argument("--no-text-normalization", action="store_true",
                    help="feed the text embedding to the network as the encoder gives it (how students were "
                         "trained before its standardisation existed)")
    st.add_argument("--clip-start-share", type=float, default=None,
                    help="share of the episodes that start at their clip's first frame, from rest, as every "
                         "evaluation episode and text command does (default 0.5; 0: all at a random phase, "
                         "as runs made before this setting)")
    st.add_argument("--cpu-minutes", type=float, default=None,
                    help="stop (and save) once the run has used this much CPU time (equal-CPU A/B arms)")
    st.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    st.add_argument("--envs", type=int, default=64, help="parallel worlds")
    st.add_argument("--seed", type=int, default=0, help="random seed")
    st.add_argument("--save-interval", type=int, default=25, help="iterations between checkpoints")
    st.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.set_defaults(handler=_train_student)


def _train_teacher(args: argparse.Namespace) -> int:
    overrides = {name: value for name, value in (("entropy_coef", args.entropy_coef),
                                                 ("num_learning_epochs", args.learning_epochs),
                                                 ("num_mini_batches", args.mini_batches),
                                                 ("torch_threads", args.torch_threads),
                                                 ("learning_rate", args.learning_rate)) if value is not None}
    return run_train_teacher(motions=args.motions, out=args.out, iterations=args.iterations, resume=args.resume,
                             num_envs=args.envs, seed=args.seed, save_interval=args.save_interval,
                             no_randomization=args.no_randomization, as_json=args.json,
                             init_from=args.init_from, ppo_overrides=overrides, preset=args.preset,
                             cpu_minutes=args.cpu_minutes, penalty_ramp_env_steps=args.penalty_ramp_env_steps,
                             reward_weights=_name_values(args.reward_weight, "--reward-weight"),
                             max_anchor_drift_m=args.max_anchor_drift_m)


def _name_values(items: list[str], flag: str) -> dict[str, float]:
    """``NAME=VALUE`` arguments as a dict (one clear error for a malformed one)."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise LwbcError(f"{flag} {item!r}: expected NAME=NUMBER, e.g. anchor_pos=1.0") from None
    return out


def _train_student(args: argparse.Namespace) -> int:
    return run_train_student(teacher=args.teacher, arch=args.arch, encoder=args.encoder, preset=args.preset,
                             motions=args.motions, out=args.out, iterations=args.iterations,
                             relative_tracking=not args.no_relative_tracking, resume=args.resume,
                             num_envs=args.envs, seed=args.seed, save_interval=args.save_interval,
                             no_randomization=args.no_randomization, as_json=args.json,
                             randomization=args.randomization, cpu_minutes=args.cpu_minutes,
                             **{name: value for name, value in (("beta_start", args.beta_start),
                                                                ("beta_iterations", args.beta_iterations),
                                                                ("buffer_capacity", args.buffer_rows),
                                                                ("updates_per_iteration", args.updates_per_iteration),
                                                                ("learning_rate", args.learning_rate),
                                                                ("lambda_kl", args.kl_weight),
                                                                ("clip_start_share", args.clip_start_share),
                                                                ("text_normalization",
                                                                 False if args.no_text_normalization else None))
                                if value is not None})


def run_train_teacher(motions: str, out: str, iterations: int, resume: bool, num_envs: int | None, seed: int,
                      save_interval: int, no_randomization: bool = False, as_json: bool = False,
                      init_from: str | None = None, ppo_overrides: dict | None = None,
                      preset: str = "paper", cpu_minutes: float | None = None,
                      penalty_ramp_env_steps: float | None = None, reward_weights: dict[str, float] | None = None,
                      max_anchor_drift_m: float | None = None) -> int:
    """Train the teacher (:func:`lwbc.train.run.train_teacher`) and print its result (rank 0 only)."""
    from lwbc.cli.output import emit
    from lwbc.train.run import train_teacher

    result = train_teacher(motions, out, iterations, resume, num_envs, seed, save_interval,
                           no_randomization=no_randomization, init_from=init_from, ppo_overrides=ppo_overrides,
                           preset=preset, cpu_minutes=cpu_minutes, penalty_ramp_env_steps=penalty_ramp_env_steps,
                           reward_weights=reward_weights, max_anchor_drift_m=max_anchor_drift_m)
    return 0 if result is None else emit(result, as_json)


def run_train_student(teacher: str, arch: str, encoder: str, preset: str, motions: str, out: str,
                      iterations: int = 1000, relative_tracking: bool = True, resume: bool = False,
                      num_envs: int = 64, seed: int = 0, save_interval: int = 25, no_randomization: bool = False,
                      as_json: bool = False, **overrides: Any) -> int:
    """Train the student (:func:`lwbc.train.student_run.train_student`) and print its result."""
    from lwbc.cli.output import emit
    from lwbc.train.student_run import train_student

    result = train_student(teacher, arch, encoder, preset, motions, out, iterations=iterations,
                           relative_tracking=relative_tracking, resume=resume, num_envs=num_envs, seed=seed,
                           save_interval=save_interval, no_randomization=no_randomization, **overrides)
    return emit(result, as_json)
