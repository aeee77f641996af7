"""``lwbc replay FILE.mcap``: re-render a recorded rollout offscreen (MP4 or PNG frames), or summarise it.

MuJoCo is imported only inside :func:`run_replay`, after :mod:`lwbc.analysis.replay` has chosen a
headless OpenGL backend.
"""

from __future__ import annotations

import argparse

from lwbc.errors import LwbcError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``replay`` subcommand."""
    p = sub.add_parser("replay", help="re-render a recorded rollout offscreen (MP4 or PNG frames), or summarise it")
    p.add_argument("path", help="rollout .mcap file (from lwbc run or lwbc eval)")
    p.add_argument("--out", default=None, help="video file (.mp4) or a folder for PNG frames")
    p.add_argument("--summary", action="store_true", help="print commands, duration, falls and metrics; no rendering")
    p.add_argument("--width", type=int, default=640, help="frame width in pixels")
    p.add_argument("--height", type=int, default=480, help="frame height in pixels")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: the 50 Hz control rate)")
    p.add_argument("--max-frames", type=int, default=None, help="render at most this many frames")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_replay(path=args.path, out=args.out, summary=args.summary,
                                                   width=args.width, height=args.height, fps=args.fps,
                                                   max_frames=args.max_frames, as_json=args.json))


def run_replay(path: str, out: str | None = None, summary: bool = False, width: int = 640, height: int = 480,
               fps: float | None = None, max_frames: int | None = None, as_json: bool = False) -> int:
    """``lwbc replay FILE.mcap --out VIDEO.mp4|DIR`` (render) or ``--summary`` (no rendering)."""
    from lwbc.analysis import replay  # first: it picks the OpenGL backend before MuJoCo loads
    from lwbc.cli.output import print_err
    from lwbc.cli.run import report_summary

    if not summary and out is None:
        raise LwbcError("lwbc replay needs --out VIDEO.mp4 or --out FOLDER (PNG frames), or --summary")
    if not summary:  # before reading or rendering anything (a huge frame used to surface as an OpenGL error)
        from lwbc.limits import MAX_FPS, MAX_IMAGE_PIXELS, check_limit

        check_limit("--width", width, 16384, minimum=16)
        check_limit("--height", height, 16384, minimum=16)
        check_limit("--width x --height (pixels)", width * height, MAX_IMAGE_PIXELS)
        if fps is not None:
            check_limit("--fps", fps, MAX_FPS, minimum=1e-3)
        if max_frames is not None:
            check_limit("--max-frames", max_frames, 10**7, minimum=1)
    rollout = replay.read_rollout(path)
    result = replay.summarize_rollout(rollout)
    if not summary:
        rendered = replay.render_rollout(rollout, out, width=width, height=height, fps=fps,  # type: ignore[arg-type]
                                         max_frames=max_frames)
        print_err(f"rendered {rendered['frames']} frames ({rendered['width']}x{rendered['height']}, "
                  f"{rendered['fps']:g} fps, MUJOCO_GL={rendered['gl_backend']}) -> {rendered['out']}")
        result["render"] = rendered
    report_summary(result, as_json)
    return 0
