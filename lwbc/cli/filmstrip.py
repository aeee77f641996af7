"""``lwbc filmstrip A.mcap B.mcap ... --out STRIP.png``: a few frames of each recorded rollout in one image.

MuJoCo is imported only inside :func:`run_filmstrip`, after :mod:`lwbc.analysis.replay` has chosen a
headless OpenGL backend.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``filmstrip`` subcommand."""
    p = sub.add_parser("filmstrip", help="a few frames of each recorded rollout side by side in one PNG")
    p.add_argument("paths", nargs="+", help="rollout .mcap files (from lwbc eval with MCAP recording, or lwbc run)")
    p.add_argument("--out", required=True, help="the .png to write")
    p.add_argument("--frames", type=int, default=5, help="frames per rollout, evenly spaced from start to end")
    p.add_argument("--width", type=int, default=320, help="width of one frame in pixels")
    p.add_argument("--height", type=int, default=240, help="height of one frame in pixels")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_filmstrip(args.paths, args.out, args.frames, args.width, args.height,
                                                      args.json))


def run_filmstrip(paths: list[str], out: str, frames: int = 5, width: int = 320, height: int = 240,
                  as_json: bool = False) -> int:
    """Write the filmstrip of ``paths`` to ``out`` (checked first: never one of the inputs)."""
    from lwbc.analysis import replay  # noqa: F401  (first: it picks the OpenGL backend before MuJoCo loads)
    from lwbc.analysis.filmstrip import render_filmstrip
    from lwbc.cli.output import print_err, print_json
    from lwbc.limits import MAX_IMAGE_PIXELS, check_limit
    from lwbc.outputs import check_output_file

    check_output_file(out, "--out", (".png",), inputs=paths)
    check_limit("--width x --height (pixels)", width * height, MAX_IMAGE_PIXELS)
    result = render_filmstrip(paths, out, frames=frames, width=width, height=height)
    if as_json:
        print_json(result)
    else:
        print_err(f"filmstrip of {len(result['rows'])} rollouts x {frames} frames -> {result['out']}")
    return 0
