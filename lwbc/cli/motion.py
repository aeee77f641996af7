"""``lwbc motion build|check|info``: write, check and inspect motion libraries."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``motion`` subcommand with its ``build``, ``check`` and ``info`` actions."""
    from lwbc.cli.parser import OneLineParser

    p = sub.add_parser("motion", help="build and inspect motion libraries")
    msub = p.add_subparsers(dest="motion_command", required=True, metavar="ACTION", parser_class=OneLineParser)
    b = msub.add_parser("build", help="retarget human motion to the G1 and write a motion library")
    b.add_argument("--source", required=True, choices=("builtin", "bvh", "humanml3d"), help="where the motion comes from")
    b.add_argument("path", nargs="?", default=None, help="folder of the bvh / humanml3d source")
    b.add_argument("--manifest", default=None, help="[bvh] JSON manifest with captions per file")
    b.add_argument("--out", required=True, help="output motion library file (.npz)")
    b.add_argument("--dof", type=int, default=27, choices=(27, 29), help="robot joints to retarget to")
    b.add_argument("--fps", type=float, default=None, help="[bvh] override the file's frame rate")
    b.add_argument("--clips", default=None, help="comma-separated clip names to build (default: all)")
    b.add_argument("--max-clips", type=int, default=None, help="build at most this many clips")
    b.add_argument("--strict", action="store_true", help="leave out clips that fail the feasibility check")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(handler=lambda args: run_motion_build(
        source=args.source, path=args.path, out=args.out, manifest=args.manifest, num_dof=args.dof, fps=args.fps,
        as_json=args.json, clips=args.clips, max_clips=args.max_clips, strict=args.strict))
    c = msub.add_parser("check", help="feasibility of each clip: ZMP vs support, joint speed and limits, foot float")
    c.add_argument("lib", metavar="LIB", help="motion library file, or 'builtin'")
    c.add_argument("--plot", default=None, metavar="DIR", help="write one PNG per clip into DIR")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(handler=lambda args: run_motion_check(lib=args.lib, as_json=args.json, plot_dir=args.plot))
    i = msub.add_parser("info", help="print a motion library's clips")
    i.add_argument("path", help="motion library file")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.set_defaults(handler=lambda args: run_motion_info(path=args.path, as_json=args.json))


def run_motion_build(source: str, path: str | None, out: str, manifest: str | None = None, num_dof: int = 27,
                     fps: float | None = None, as_json: bool = False, clips: str | None = None,
                     max_clips: int | None = None, strict: bool = False) -> int:
    """Build the library (:func:`lwbc.motion.build.build_library_file`); one line or one JSON object."""
    from pathlib import Path

    from lwbc.cli.output import print_json
    from lwbc.outputs import check_output_file

    # the output is checked before the retargeting stack loads (scipy and MuJoCo take seconds);
    # build_library_file checks it again against the exact source files it reads
    folder = Path(path) if path else None
    sources = sorted(str(p) for p in folder.iterdir()) if folder is not None and folder.is_dir() else [path]
    check_output_file(out, "--out", (".npz",), inputs=[*sources, manifest])
    from lwbc.motion.build import build_library_file, build_summary_line

    summary = build_library_file(source, path, out, manifest=manifest, num_dof=num_dof, fps=fps, clips=clips,
                                 max_clips=max_clips, strict=strict)
    if as_json:
        print_json(summary)
    else:
        print(build_summary_line(summary))
    return 0


def run_motion_check(lib: str, as_json: bool = False, plot_dir: str | None = None) -> int:
    """Check every clip; the report as a table, or one JSON object. Exit 0 whatever the verdicts."""
    from lwbc.cli.output import print_json
    from lwbc.motion.checkrun import check_library, check_report_text

    summary, cfg = check_library(lib, plot_dir)
    if as_json:
        print_json(summary)
    else:
        print(check_report_text(summary, cfg))
    return 0


def run_motion_info(path: str, as_json: bool = False) -> int:
    """A library's clips: a header line and a table, or one JSON object."""
    from lwbc.cli.output import print_json
    from lwbc.motion.build import library_info, library_table

    info, library = library_info(path)
    if as_json:
        print_json(info)
        return 0
    print(f"{path}: motion library v{library.format_version}, {library.num_dof} DoF, {library.fps:g} fps, "
          f"{len(library)} clips, {info['duration_s']:.1f} s")
    print(library_table(library))
    return 0
