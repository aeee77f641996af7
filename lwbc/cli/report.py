"""``lwbc report DIR``: rebuild ``report.md`` and its figures from a result folder's saved files."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``report`` subcommand."""
    p = sub.add_parser("report", help="rebuild report.md and figures of an `lwbc eval` result folder")
    p.add_argument("dir", help="result folder written by lwbc eval")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_report(args.dir, as_json=args.json))


def run_report(result_dir: str, as_json: bool = False) -> int:
    """Write the report; the text line goes to stdout (stderr with ``--json``, then one JSON object)."""
    from lwbc.analysis.report import build_report
    from lwbc.cli.output import print_json, print_text

    path = build_report(result_dir)
    figures = sorted(p.name for p in path.parent.glob("*.png"))
    print_text(f"wrote {path} ({len(figures)} figures)", as_json)
    if as_json:
        print_json({"report": str(path), "figures": figures})
    return 0
