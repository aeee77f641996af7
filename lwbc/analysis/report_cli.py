"""Entry points of ``lwbc report DIR``, ``lwbc compare DIR_A DIR_B`` and ``lwbc tsne --policy CKPT``.

Human-readable text goes to stdout, or to stderr with ``--json``, whose one JSON object is then
the last line of stdout.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


def _emit(text: str, result: dict[str, Any], as_json: bool) -> None:
    print(text, file=sys.stderr if as_json else sys.stdout)
    if as_json:
        from lwbc.cli import print_json

        print_json(result)


def run_report(result_dir: str, as_json: bool = False) -> int:
    """``lwbc report DIR``: rebuild ``report.md`` and its figures from the folder's saved files."""
    from lwbc.analysis.report import build_report

    path = build_report(result_dir)
    figures = sorted(p.name for p in path.parent.glob("*.png"))
    _emit(f"wrote {path} ({len(figures)} figures)", {"report": str(path), "figures": figures}, as_json)
    return 0


def run_compare(dir_a: str, dir_b: str, out: str | None = None, as_json: bool = False) -> int:
    """``lwbc compare DIR_A DIR_B [--out DIR]``: paired differences B - A, printed and written."""
    from lwbc.analysis.compare import compare_results, comparison_json, comparison_markdown, write_comparison

    comparison = compare_results(dir_a, dir_b)
    md, js = write_comparison(comparison, out)
    result = dict(comparison_json(comparison), comparison_md=str(md), comparison_json=str(js))
    _emit(comparison_markdown(comparison) + f"\nwrote {md} and {js}", result, as_json)
    return 0


def run_tsne_cli(policy: str, suite: str | None, out: str, as_json: bool = False, motions: str = "builtin") -> int:
    """``lwbc tsne --policy CKPT|RESULT_DIR|latents.npz [--suite SUITE] --out PNG``."""
    from lwbc.analysis.tsne import run_tsne

    result = run_tsne(policy, suite, Path(out), motions=motions)
    sil = result["silhouette"]
    text = (f"t-SNE of {result['tsne_points']} latent means ({result['points']} collected, {result['commands']} "
            f"commands) from {result['source']}; silhouette by category "
            f"{'n/a' if sil is None else f'{sil:.3f}'} -> {result['out']}")
    _emit(text, result, as_json)
    return 0


__all__ = ["run_report", "run_compare", "run_tsne_cli"]
