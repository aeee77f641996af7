"""``lwbc run --policy CKPT PLAN``: a student follows a timed plan of text commands; an MCAP rollout is recorded.

The short human-readable report goes to stdout (stderr with ``--json``, whose one JSON object is
then the last line of stdout).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, TextIO

from lwbc.errors import LwbcError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser("run", help="run a student through a timed command plan, recording an MCAP rollout",
                       description="Run a student through a timed command plan, recording an MCAP rollout. --json "
                                   "reports per plan line the command family, the behaviour signature and "
                                   "command_fidelity against the built-in library.")
    p.add_argument("--policy", required=True, help="student checkpoint (.pt / .onnx), or a shipped name: cvae, mlp")
    p.add_argument("plan", help="plan file of '<text command>: <seconds>' lines, or - for stdin; a '[family] ' "
                                "prefix names the command family scored (default: inferred from the text)")
    p.add_argument("--out", default=None, help="output .mcap file (default: <plan name>.mcap here)")
    p.add_argument("--seed", type=int, default=0, help="random seed (randomisation, pushes)")
    p.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    p.add_argument("--text-rate", type=float, default=10.0, help="text-embedding refresh rate in Hz (divides 50)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_run(policy=args.policy, plan=args.plan, out=args.out, seed=args.seed,
                                                no_randomization=args.no_randomization,
                                                text_rate_hz=args.text_rate, as_json=args.json))


def default_rollout_path(plan: str) -> Path:
    """Where ``lwbc run`` writes without ``--out``: ``<plan name>.mcap`` here (``plan.mcap`` for stdin)."""
    return Path("plan.mcap" if plan == "-" else Path(plan).with_suffix(".mcap").name)


def format_summary(summary: dict[str, Any]) -> str:
    """The human-readable report of a rollout summary."""
    lines = [f"duration {summary['duration_s']:.2f} s of {summary['planned_duration_s']:.2f} s planned "
             f"({summary['steps']} steps); falls {summary['falls']}"
             + (f" (first at {summary['first_fall_s']:.2f} s)" if summary.get("first_fall_s") is not None else "")
             + f"; simulator failures {summary['sim_failures']}"]
    for i, c in enumerate(summary["commands"]):
        extra = (f", travel {c['base_travel_m']:.2f} m, falls {c['falls']}" if c["steps"] else ", not reached")
        lines.append(f"  [{i}] {c['start_s']:6.2f} s +{c['duration_s']:.2f} s  {c['text']!r}{extra}")
    metrics = [k for k in ("mean_base_height_m", "base_travel_m", "base_path_length_m", "mean_joint_speed_rad_per_s",
                           "mean_action_rate_rad_per_s", "mean_keypoint_err_m", "mean_keypoint_tracking")
               if k in summary]
    if metrics:
        lines.append("  " + ", ".join(f"{k} {summary[k]:.3f}" for k in metrics))
    if summary.get("warning"):
        lines.append(f"warning: {summary['warning']}")
    return "\n".join(lines)


def report_summary(summary: dict[str, Any], as_json: bool) -> None:
    """Print a rollout summary: the text report, then (``as_json``) the JSON line."""
    from lwbc.cli.output import print_json, print_text

    print_text(format_summary(summary), as_json)
    if as_json:
        print_json(summary)


def run_run(policy: str, plan: str, out: str | None = None, seed: int = 0, no_randomization: bool = False,
            text_rate_hz: float = 10.0, as_json: bool = False, stdin: TextIO | None = None) -> int:
    """``lwbc run --policy CKPT PLAN``: one world follows the plan without resets; writes an MCAP rollout."""
    from lwbc.cli.output import print_err
    from lwbc.eval.plan import read_plan
    from lwbc.eval.rollout import run_plan
    from lwbc.outputs import check_output_file
    from lwbc.policies.checkpoint import resolve_checkpoint

    if seed < 0:
        raise LwbcError(f"--seed must be >= 0, got {seed}")
    from lwbc.robot.g1 import make_g1_cfg

    control_hz = make_g1_cfg().control_hz  # checked before loading anything: the text is re-read every stride steps
    stride = control_hz / text_rate_hz if text_rate_hz > 0 else 0.0
    if not (stride >= 1 and abs(stride - round(stride)) < 1e-6):
        raise LwbcError(f"--text-rate must divide the {control_hz:g} Hz control rate (e.g. 10, 25, 50), "
                        f"got {text_rate_hz!r}")
    checkpoint = resolve_checkpoint(policy)
    out_path = check_output_file(out if out is not None else default_rollout_path(plan), "--out",
                                 (".mcap",), inputs=[plan, checkpoint])
    parsed = read_plan(plan, stdin=stdin)
    import torch

    # One world at batch 1: more torch threads only contend for the cores (measured ~10x slower
    # per step on a busy 2-core machine with the default thread count).
    torch.set_num_threads(1)
    from lwbc.policies.loading import load_policy

    loaded = load_policy(checkpoint)
    print_err(f"running {len(parsed.commands)} command(s), {parsed.duration_s:.2f} s, with {loaded.kind} "
              f"{checkpoint} (seed {seed}, randomisation {'off' if no_randomization else 'on'})")
    from lwbc.eval.plan import PlanProgress

    result = run_plan(loaded, parsed, out_path, seed=seed, randomize=not no_randomization,
                      text_rate_hz=text_rate_hz, checkpoint=checkpoint, progress=PlanProgress(parsed))
    summary = dict(result.summary, policy=str(checkpoint), plan=parsed.source)
    report_summary(summary, as_json)
    print_err(f"wrote {out_path}")
    return 0
