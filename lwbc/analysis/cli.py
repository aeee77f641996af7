"""Entry points of ``lwbc run`` (follow a timed command plan) and ``lwbc replay`` (re-render a rollout).

Both print a short human-readable report (stdout; stderr with ``--json``, whose one JSON object
is then the last line of stdout). Heavy modules are imported inside the functions: the replay
module must be imported before MuJoCo so it can choose a headless OpenGL backend.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, TextIO

from lwbc.errors import LwbcError


def default_rollout_path(plan: str) -> Path:
    """Where ``lwbc run`` writes without ``--out``: ``<plan name>.mcap`` here (``plan.mcap`` for stdin)."""
    return Path("plan.mcap" if plan == "-" else Path(plan).with_suffix(".mcap").name)


def format_summary(summary: dict[str, Any]) -> str:
    """The human-readable report of a rollout summary."""
    lines = [f"duration {summary['duration_s']:.2f} s of {summary['planned_duration_s']:.2f} s planned "
             f"({summary['steps']} steps); falls {summary['falls']}"
             + (f" (first at {summary['first_fall_s']:.2f} s)" if summary.get("first_fall_s") is not None else "")
             + f"; simulator failures {summary['sim_failures']}"]
    for i, c in enumerate(summary["commands"]):
        extra = (f", travel {c['base_travel_m']:.2f} m, falls {c['falls']}" if c["steps"] else ", not reached")
        lines.append(f"  [{i}] {c['start_s']:6.2f} s +{c['duration_s']:.2f} s  {c['text']!r}{extra}")
    metrics = [k for k in ("mean_base_height_m", "base_travel_m", "base_path_length_m", "mean_joint_speed_rad_per_s",
                           "mean_action_rate_rad_per_s", "mean_keypoint_err_m", "mean_keypoint_tracking")
               if k in summary]
    if metrics:
        lines.append("  " + ", ".join(f"{k} {summary[k]:.3f}" for k in metrics))
    if summary.get("warning"):
        lines.append(f"warning: {summary['warning']}")
    return "\n".join(lines)


def _report(summary: dict[str, Any], as_json: bool) -> None:
    text = format_summary(summary)
    print(text, file=sys.stderr if as_json else sys.stdout)
    if as_json:
        from lwbc.cli import print_json

        print_json(summary)


def run_run(policy: str, plan: str, out: str | None = None, seed: int = 0, no_randomization: bool = False,
            text_rate_hz: float = 10.0, as_json: bool = False, stdin: TextIO | None = None) -> int:
    """``lwbc run --policy CKPT PLAN``: one world follows the plan without resets; writes an MCAP rollout."""
    from lwbc.eval.plan import read_plan
    from lwbc.eval.rollout import run_plan
    from lwbc.policies.checkpoint import load_policy, resolve_checkpoint

    from lwbc.outputs import check_output_file

    if seed < 0:
        raise LwbcError(f"--seed must be >= 0, got {seed}")
    from lwbc.robot.g1 import make_g1_cfg

    control_hz = make_g1_cfg().control_hz  # checked before loading anything: the text is re-read every stride steps
    stride = control_hz / text_rate_hz if text_rate_hz > 0 else 0.0
    if not (stride >= 1 and abs(stride - round(stride)) < 1e-6):
        raise LwbcError(f"--text-rate must divide the {control_hz:g} Hz control rate (e.g. 10, 25, 50), "
                        f"got {text_rate_hz!r}")
    checkpoint = resolve_checkpoint(policy)
    out_path = check_output_file(out if out is not None else default_rollout_path(plan), "--out",
                                 (".mcap",), inputs=[plan, checkpoint])
    parsed = read_plan(plan, stdin=stdin)
    import torch

    # One world at batch 1: more torch threads only contend for the cores (measured ~10x slower
    # per step on a busy 2-core machine with the default thread count).
    torch.set_num_threads(1)
    loaded = load_policy(checkpoint)
    print(f"running {len(parsed.commands)} command(s), {parsed.duration_s:.2f} s, with {loaded.kind} "
          f"{checkpoint} (seed {seed}, randomisation {'off' if no_randomization else 'on'})", file=sys.stderr)
    from lwbc.eval.plan import PlanProgress

    result = run_plan(loaded, parsed, out_path, seed=seed, randomize=not no_randomization,
                      text_rate_hz=text_rate_hz, checkpoint=checkpoint, progress=PlanProgress(parsed))
    summary = dict(result.summary, policy=str(checkpoint), plan=parsed.source)
    _report(summary, as_json)
    print(f"wrote {out_path}", file=sys.stderr)
    return 0


def run_replay(path: str, out: str | None = None, summary: bool = False, width: int = 640, height: int = 480,
               fps: float | None = None, max_frames: int | None = None, as_json: bool = False) -> int:
    """``lwbc replay FILE.mcap --out VIDEO.mp4|DIR`` (render) or ``--summary`` (no rendering)."""
    from lwbc.analysis import replay  # first: it picks the OpenGL backend before MuJoCo loads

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
        print(f"rendered {rendered['frames']} frames ({rendered['width']}x{rendered['height']}, "
              f"{rendered['fps']:g} fps, MUJOCO_GL={rendered['gl_backend']}) -> {rendered['out']}", file=sys.stderr)
        result["render"] = rendered
    _report(result, as_json)
    return 0


__all__ = ["default_rollout_path", "format_summary", "run_run", "run_replay"]
