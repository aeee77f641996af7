"""``lwbc tsne --policy CKPT|RESULT_DIR|latents.npz --out PNG``: t-SNE of a CVAE's latent means per command.

Saved latents (a result folder or ``latents.npz``) are read; for a checkpoint they are collected
now by rolling the student out (:func:`lwbc.eval.latent.collect_latents`).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``tsne`` subcommand."""
    p = sub.add_parser("tsne", help="t-SNE of a CVAE's latent means (checkpoint, result folder or latents.npz)")
    p.add_argument("--policy", required=True, help="CVAE checkpoint, result folder or latents.npz")
    p.add_argument("--suite", default=None, help="commands suite whose commands to roll out (default: 9 built-in)")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_tsne_cli(args.policy, args.suite, args.out, as_json=args.json,
                                                     motions=args.motions))


def run_tsne(policy: str, suite: str | None, out_png: str | Path, motions: str = "builtin") -> dict:
    """The t-SNE figure of a CVAE's latents (from a result folder / ``latents.npz``, or collected now)."""
    from lwbc.analysis.tsne import find_latents, tsne_figure
    from lwbc.eval.collect import collect_latents
    from lwbc.eval.latent import read_latents
    from lwbc.outputs import check_output_file

    out_png = check_output_file(out_png, "--out", (".png",), inputs=[policy, suite])
    source = Path(policy)
    if source.is_dir() or source.suffix == ".npz":
        latents_path = find_latents(source)
        latents = read_latents(latents_path)
        origin = str(latents_path)
    else:
        latents = collect_latents(policy, suite, motions)
        origin = f"rollouts of {policy} on {suite or 'the default t-SNE commands'}"
    return tsne_figure(latents, out_png, origin)


def run_tsne_cli(policy: str, suite: str | None, out: str, as_json: bool = False, motions: str = "builtin") -> int:
    """Draw the figure; one text line (stderr with ``--json``, then one JSON object)."""
    from lwbc.cli.output import print_json, print_text

    result = run_tsne(policy, suite, Path(out), motions=motions)
    sil = result["silhouette"]
    text = (f"t-SNE of {result['tsne_points']} latent means ({result['points']} collected, {result['commands']} "
            f"commands) from {result['source']}; silhouette by category "
            f"{'n/a' if sil is None else f'{sil:.3f}'} -> {result['out']}")
    print_text(text, as_json)
    if as_json:
        print_json(result)
    return 0
