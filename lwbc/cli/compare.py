"""``lwbc compare DIR_A DIR_B``: paired differences (B - A) between two result folders of one suite."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand."""
    p = sub.add_parser("compare", help="paired differences (B - A) between two result folders of one suite")
    p.add_argument("dir_a", help="baseline result folder")
    p.add_argument("dir_b", help="result folder compared against the baseline")
    p.add_argument("--out", default=None, help="where to write comparison.md / .json (default: DIR_B)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_compare(args.dir_a, args.dir_b, out=args.out, as_json=args.json))


def run_compare(dir_a: str, dir_b: str, out: str | None = None, as_json: bool = False) -> int:
    """Compare, write ``comparison.md`` / ``.json``, print the table (stderr with ``--json``, then one JSON object)."""
    from lwbc.analysis.compare import compare_results, comparison_json, comparison_markdown, write_comparison
    from lwbc.cli.output import print_json, print_text

    comparison = compare_results(dir_a, dir_b)
    md, js = write_comparison(comparison, out)
    result = dict(comparison_json(comparison), comparison_md=str(md), comparison_json=str(js))
    print_text(comparison_markdown(comparison) + f"\nwrote {md} and {js}", as_json)
    if as_json:
        print_json(result)
    return 0
