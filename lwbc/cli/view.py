"""``lwbc view FILE.mcap`` / ``lwbc view --policy CKPT --text "…"``: the web 3D viewer on localhost."""

from __future__ import annotations

import argparse

from lwbc.errors import LwbcError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``view`` subcommand."""
    p = sub.add_parser("view", help="web 3D viewer on localhost: a recorded rollout, or live text-driven play",
                       description="Serve a web 3D viewer (viser) on localhost: FILE.mcap with a timeline, or "
                                   "--policy CKPT --text '...' for live play.")
    p.add_argument("path", nargs="?", default=None, help="rollout .mcap file (from lwbc run or lwbc eval)")
    p.add_argument("--policy", default=None, help="[live] student checkpoint or shipped name: cvae, mlp")
    p.add_argument("--text", default=None, help="[live] the first command (change it on the page)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default: this machine only)")
    p.add_argument("--time", type=float, default=0.0, help="[FILE] where the timeline starts (s)")
    p.add_argument("--seconds", type=float, default=None, help="stop serving after this many seconds (default: "
                   "until Ctrl-C)")
    p.add_argument("--json", action="store_true", help="print one JSON object when the server stops")
    p.set_defaults(handler=lambda args: run_view(path=args.path, policy=args.policy, text=args.text, host=args.host,
                                                 port=args.port, seconds=args.seconds, as_json=args.json,
                                                 start_s=args.time))


def run_view(path: str | None = None, policy: str | None = None, text: str | None = None, host: str = "127.0.0.1",
             port: int = 8080, seconds: float | None = None, as_json: bool = False, start_s: float = 0.0) -> int:
    """Serve the viewer until ``seconds`` pass or Ctrl-C; one JSON object when it stops (``as_json``)."""
    from lwbc.cli.output import print_err, print_json

    if (path is None) == (policy is None):
        raise LwbcError("lwbc view needs a rollout FILE.mcap, or --policy CKPT --text '...' for live play (not both)")
    if path is not None and text is not None:
        raise LwbcError("--text goes with --policy (live play); a recorded rollout has its own commands")
    if seconds is not None and not seconds > 0:
        raise LwbcError(f"--seconds must be > 0, got {seconds}")
    from lwbc.analysis.viewer import check_port_free, view_live, view_rollout

    if path is not None:
        from lwbc.eval.recording import read_rollout

        read_rollout(path)  # a missing or foreign file fails before a server starts
        check_port_free(host, port)
        print_err(f"serving {path} on http://{host}:{port} (Ctrl-C to stop)")
        result = view_rollout(path, host=host, port=port, serve_s=seconds, start_s=start_s)
    else:
        check_port_free(host, port)
        print_err(f"live play of {policy} on http://{host}:{port} (Ctrl-C to stop)")
        result = view_live(policy, text or "", host=host, port=port, serve_s=seconds)  # type: ignore[arg-type]
    if as_json:
        print_json(result)
    return 0
