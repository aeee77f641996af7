"""``lwbc eval SUITE --policy CKPT …``: run a shipped or user suite, write the result folder and its report."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``eval`` subcommand."""
    p = sub.add_parser("eval", help="run an evaluation suite for one or more policies")
    p.add_argument("suite", help="suite file, or a shipped suite name (paper, smoke, tracking)")
    p.add_argument("--policy", action="append", required=True,
                   help="checkpoint, .onnx export, shipped name (teacher, cvae, mlp), or a test controller: "
                        "test:reference / test:stand / test:kinematic / test:home (repeatable)")
    p.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    p.add_argument("--out", default=None, help="result folder (default: eval/<suite name>)")
    p.add_argument("--commands", default=None, help="text commands file (one per line) for a commands suite")
    p.add_argument("--resume", action="store_true", help="keep the finished episodes in --out and run the rest")
    p.add_argument("--seeds", type=int, default=None,
                   help="episodes per clip or command instead of the suite's (e.g. 6 for tighter CIs)")
    p.add_argument("--mjcf", default=None, help="evaluate on this external G1 MJCF (sim2sim; joints matched by name, "
                   "e.g. the variant from `lwbc export --mjcf`)")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the suite's units on a Ray cluster: no ADDRESS starts a local one, 'auto' or HOST:PORT "
                   "joins one (needs pip install -e \".[distributed]\"); results are identical to a local run")
    p.add_argument("--ray-workers", type=int, default=None, help="[--ray] workers (default: one per CPU of the cluster)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_eval)


def write_report(out_dir: Path) -> dict[str, Any]:
    """Build ``report.md`` of a written result folder (the analysis stage); its path for the result."""
    from lwbc.analysis.report import build_report

    return {"report": str(build_report(out_dir))}


def _eval(args: argparse.Namespace) -> int:
    return run_eval(suite=args.suite, policies=args.policy, out=args.out, commands=args.commands,
                    motions=args.motions, resume=args.resume, as_json=args.json, finish=write_report,
                    mjcf=args.mjcf, ray=args.ray, ray_workers=args.ray_workers, seeds=args.seeds)


def run_eval(suite: str, policies: list[str], out: str | None = None, commands: str | None = None,
             motions: str = "builtin", resume: bool = False, as_json: bool = False, threads: int = 0,
             finish: Any = None, mjcf: str | None = None, ray: str | None = None,
             ray_workers: int | None = None, seeds: int | None = None) -> int:
    """Run the suite (:func:`lwbc.eval.evaluate.evaluate_suite`) and print its result: one JSON object
    with ``as_json``, else, for a person at a terminal, the headline table and where the rest is."""
    from lwbc.cli.output import print_json
    from lwbc.eval.evaluate import evaluate_suite
    from lwbc.eval.human import human_summary

    result, summary = evaluate_suite(suite, policies, out=out, commands=commands, motions=motions, resume=resume,
                                     threads=threads, finish=finish, mjcf=mjcf, ray=ray, ray_workers=ray_workers,
                                     seeds=seeds)
    if as_json:
        print_json(result)
    else:
        print(human_summary(summary, result))
    return 0
