"""``lwbc training-report teacher|students|progress``: the pages of reports/teacher and reports/students."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``training-report`` subcommand."""
    p = sub.add_parser("training-report", help="write reports/teacher or reports/students from saved runs "
                       "and an `lwbc eval tracking` result folder; `progress`: a run's curve against CPU-hours "
                       "and the success of its evaluated snapshots")
    p.add_argument("kind", choices=("teacher", "students", "progress"))
    p.add_argument("--run", action="append", required=True,
                   help="run folder (teacher, progress), or NAME=DIR per student (repeatable; DIR may be the "
                   "student checkpoint when its run is not kept)")
    p.add_argument("--eval", required=True, dest="eval_dir", action="append",
                   help="`lwbc eval tracking` result folder (progress: one per evaluated snapshot, repeatable)")
    p.add_argument("--out", required=True, help="report folder (e.g. reports/teacher)")
    p.add_argument("--shipped", help="where the checkpoint ships, to name on the page")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_training_report(args.kind, args.run, args.eval_dir, args.out,
                                                            shipped=args.shipped, as_json=args.json))


def run_training_report(kind: str, runs: list[str], eval_dir: str | list[str], out: str, shipped: str | None = None,
                        as_json: bool = False) -> int:
    """Write the page; ``wrote PAGE`` on stdout (stderr with ``--json``, then one JSON object)."""
    from lwbc.analysis.training_pages import write_training_report
    from lwbc.cli.output import print_json, print_text

    result = write_training_report(kind, runs, eval_dir, out, shipped=shipped)
    print_text(f"wrote {result['report']}", as_json)
    if as_json:
        print_json(result)
    return 0
