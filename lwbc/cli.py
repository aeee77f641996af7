"""The ``lwbc`` command line: each subcommand parses its arguments and calls one ``run_*`` function.

Heavy modules are imported inside the handlers so ``lwbc --help`` and ``lwbc info`` stay fast.
Every ``--json`` flag prints exactly one JSON object as the last line of stdout; progress goes
to stderr. Any :class:`~lwbc.errors.LwbcError` and any argument error is printed as one line on
stderr, exit status 2; an unexpected internal error prints one line naming the log file that holds
its traceback, exit status 1.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from lwbc import __version__
from lwbc.errors import LwbcError
from lwbc.train.run import MOTIONS_HELP as MOTIONS_HELP_TEXT

Handler = Callable[[argparse.Namespace], int]


def print_json(obj: dict) -> None:
    """Print one JSON object on a single line of stdout (the last thing a ``--json`` command prints)."""
    sys.stdout.write(json.dumps(obj, sort_keys=False) + "\n")
    sys.stdout.flush()


def _info(args: argparse.Namespace) -> int:
    from lwbc.robot.info import run_info

    return run_info(num_dof=args.dof, mjcf=args.mjcf, as_json=args.json)


def _demo(args: argparse.Namespace) -> int:
    from lwbc.sim.bench import run_demo

    return run_demo(envs=args.envs, seconds=args.seconds)


def _bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from lwbc.sim.bench import run_bench_env

        return run_bench_env(envs=args.envs or 64, seconds=args.seconds, threads=args.threads, as_json=args.json)
    if args.what == "retarget":
        from lwbc.motion.bench import run_bench_retarget

        return run_bench_retarget(as_json=args.json, include_cmu=not args.no_cmu)
    if args.what == "train":
        from lwbc.train.bench import run_bench_train

        return run_bench_train(envs=args.envs, iterations=args.iterations, as_json=args.json,
                               preset=args.teacher_preset)
    if args.what == "policy":
        from lwbc.policies.bench import run_bench_policy

        return run_bench_policy(arch=args.arch, preset=args.preset, as_json=args.json)
    raise LwbcError(f"unknown benchmark {args.what!r}; valid: env, retarget, train, policy")


def _export(args: argparse.Namespace) -> int:
    from lwbc.policies.export_checks import check_export_args

    check_export_args(args.policy, args.onnx, args.rsl_rl, args.mjcf)  # before torch loads (seconds)
    from lwbc.policies.export import run_export

    return run_export(policy=args.policy, onnx_path=args.onnx, as_json=args.json, rsl_rl_path=args.rsl_rl,
                      mjcf_path=args.mjcf, variant_seed=args.variant_seed)


def _eval(args: argparse.Namespace) -> int:
    from lwbc.eval.cli import run_eval

    def write_report(out_dir: Path) -> dict:
        from lwbc.analysis.report import build_report

        return {"report": str(build_report(out_dir))}

    return run_eval(suite=args.suite, policies=args.policy, out=args.out, commands=args.commands,
                    motions=args.motions, resume=args.resume, as_json=args.json, finish=write_report,
                    mjcf=args.mjcf, ray=args.ray, ray_workers=args.ray_workers)


def _run(args: argparse.Namespace) -> int:
    from lwbc.analysis.cli import run_run

    return run_run(policy=args.policy, plan=args.plan, out=args.out, seed=args.seed,
                   no_randomization=args.no_randomization, text_rate_hz=args.text_rate, as_json=args.json)


def _replay(args: argparse.Namespace) -> int:
    from lwbc.analysis.cli import run_replay

    return run_replay(path=args.path, out=args.out, summary=args.summary, width=args.width, height=args.height,
                      fps=args.fps, max_frames=args.max_frames, as_json=args.json)


def _view(args: argparse.Namespace) -> int:
    from lwbc.analysis.viewer import run_view

    return run_view(path=args.path, policy=args.policy, text=args.text, host=args.host, port=args.port,
                    seconds=args.seconds, as_json=args.json, start_s=args.time)


def _training_report(args: argparse.Namespace) -> int:
    from lwbc.analysis.training_pages import run_training_report

    return run_training_report(args.kind, args.run, args.eval_dir, args.out, shipped=args.shipped, as_json=args.json)


def _report(args: argparse.Namespace) -> int:
    from lwbc.analysis.report_cli import run_report

    return run_report(args.dir, as_json=args.json)


def _compare(args: argparse.Namespace) -> int:
    from lwbc.analysis.report_cli import run_compare

    return run_compare(args.dir_a, args.dir_b, out=args.out, as_json=args.json)


def _tsne(args: argparse.Namespace) -> int:
    from lwbc.analysis.report_cli import run_tsne_cli

    return run_tsne_cli(args.policy, args.suite, args.out, as_json=args.json, motions=args.motions)


def _train_student(args: argparse.Namespace) -> int:
    from lwbc.train.student_run import run_train_student

    return run_train_student(teacher=args.teacher, arch=args.arch, encoder=args.encoder, preset=args.preset,
                             motions=args.motions, out=args.out, iterations=args.iterations,
                             relative_tracking=not args.no_relative_tracking, resume=args.resume,
                             num_envs=args.envs, seed=args.seed, save_interval=args.save_interval,
                             no_randomization=args.no_randomization, as_json=args.json)


def _train(args: argparse.Namespace) -> int:
    from lwbc.train.run import run_train_teacher

    overrides = {name: value for name, value in (("entropy_coef", args.entropy_coef),
                                                 ("num_learning_epochs", args.learning_epochs),
                                                 ("num_mini_batches", args.mini_batches),
                                                 ("torch_threads", args.torch_threads)) if value is not None}
    return run_train_teacher(motions=args.motions, out=args.out, iterations=args.iterations, resume=args.resume,
                             num_envs=args.envs, seed=args.seed, save_interval=args.save_interval,
                             no_randomization=args.no_randomization, as_json=args.json,
                             init_from=args.init_from, ppo_overrides=overrides, preset=args.preset,
                             cpu_minutes=args.cpu_minutes)


def _motion_build(args: argparse.Namespace) -> int:
    from lwbc.motion.build import run_motion_build

    return run_motion_build(source=args.source, path=args.path, out=args.out, manifest=args.manifest,
                            num_dof=args.dof, fps=args.fps, as_json=args.json, clips=args.clips,
                            max_clips=args.max_clips, strict=args.strict)


def _motion_check(args: argparse.Namespace) -> int:
    from lwbc.motion.checkrun import run_motion_check

    return run_motion_check(lib=args.lib, as_json=args.json, plot_dir=args.plot)


def _motion_info(args: argparse.Namespace) -> int:
    from lwbc.motion.build import run_motion_info

    return run_motion_info(path=args.path, as_json=args.json)


class OneLineParser(argparse.ArgumentParser):
    """argparse with lwbc's error format: one ``lwbc: error: ...`` line naming the command's
    ``--help``, exit status 2 (argparse prints the whole usage block first)."""

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2."""
        self.exit(2, f"lwbc: error: {self.prog}: {one_line(message)} (see {self.prog} --help)\n")


_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def one_line(text: object) -> str:
    """A message as one line: colour codes removed, line breaks and runs of spaces folded."""
    return " ".join(_ANSI.sub("", str(text)).split())


def crash_log_dir() -> Path:
    """Where the full traceback of an unexpected error is written (``$LWBC_LOG_DIR`` or ~/.cache/lwbc/logs)."""
    return Path(os.environ.get("LWBC_LOG_DIR", Path.home() / ".cache" / "lwbc" / "logs"))


def report_internal_error(error: BaseException) -> Path | None:
    """Write the traceback of an unexpected error to a log file; returns its path (None if unwritable)."""
    import time
    import traceback

    try:
        folder = crash_log_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
        path.write_text(f"lwbc {__version__} {' '.join(sys.argv)}\n" + "".join(
            traceback.format_exception(type(error), error, error.__traceback__)))
        return path
    except OSError:
        return None


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = OneLineParser(prog="lwbc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"lwbc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)

    p = sub.add_parser("info", help="print the G1 model summary")
    p.add_argument("--dof", type=int, default=27, choices=(27, 29), help="27 (paper) or 29 actuated joints")
    p.add_argument("--mjcf", default=None, help="validate and summarise an external G1 MJCF instead")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_info)

    p = sub.add_parser("demo", help="build the G1, step the batched simulator, print throughput")
    p.add_argument("--envs", type=int, default=64, help="number of parallel worlds")
    p.add_argument("--seconds", type=float, default=5.0, help="wall-clock seconds to run")
    p.set_defaults(handler=_demo)

    p = sub.add_parser("bench", help="performance benchmarks")
    p.add_argument("what", choices=("env", "retarget", "train", "policy"), help="what to benchmark")
    p.add_argument("--envs", type=int, default=None, help="[env, train] number of worlds (env: 64; train: the "
                   "preset's, 256 tracker / 64 paper)")
    p.add_argument("--iterations", type=int, default=5, help="[train] PPO iterations to time")
    p.add_argument("--teacher-preset", default="tracker", choices=("paper", "tracker"),
                   help="[train] teacher configuration to time")
    p.add_argument("--seconds", type=float, default=10.0, help="[env] seconds per measurement")
    p.add_argument("--threads", type=int, default=0, help="[env] worker threads (0: all cores)")
    p.add_argument("--no-cmu", action="store_true", help="[retarget] skip the CMU clips")
    p.add_argument("--arch", default="cvae", choices=("cvae", "mlp"), help="[policy] student architecture")
    p.add_argument("--preset", default="paper", choices=("paper", "compact"), help="[policy] width preset")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_bench)

    p = sub.add_parser("export", help="export a policy to deployable ONNX (checked against torch) or rsl-rl's "
                       "checkpoint layout; write the sim2sim variant G1 as MJCF")
    p.add_argument("--policy", default=None, help="checkpoint file, or a shipped name: teacher, cvae, mlp")
    p.add_argument("--onnx", default=None, help="output .onnx file (deployment metadata included)")
    p.add_argument("--rsl-rl", default=None, help="[teacher] output .pt that rsl-rl's OnPolicyRunner.load reads")
    p.add_argument("--mjcf", default=None, help="output .xml: the variant G1 (other masses, friction, collision "
                   "geometry, joint order) for `lwbc eval --mjcf`")
    p.add_argument("--variant-seed", type=int, default=0, help="[--mjcf] seed of the variant's perturbations")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_export)

    p = sub.add_parser("eval", help="run an evaluation suite for one or more policies")
    p.add_argument("suite", help="suite file, or a shipped suite name (paper, smoke, tracking)")
    p.add_argument("--policy", action="append", required=True,
                   help="checkpoint, .onnx export, shipped name, or test:reference / test:home (repeatable)")
    p.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    p.add_argument("--out", default=None, help="result folder (default: eval/<suite name>)")
    p.add_argument("--commands", default=None, help="text commands file (one per line) for a commands suite")
    p.add_argument("--resume", action="store_true", help="keep the finished episodes in --out and run the rest")
    p.add_argument("--mjcf", default=None, help="evaluate on this external G1 MJCF (sim2sim; joints matched by name, "
                   "e.g. the variant from `lwbc export --mjcf`)")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the suite's units on a Ray cluster: no ADDRESS starts a local one, 'auto' or HOST:PORT "
                   "joins one (needs pip install -e \".[distributed]\"); results are identical to a local run")
    p.add_argument("--ray-workers", type=int, default=None, help="[--ray] workers (default: one per CPU of the cluster)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_eval)

    p = sub.add_parser("run", help="run a student through a timed command plan, recording an MCAP rollout",
                       description="Run a student through a timed command plan, recording an MCAP rollout. --json "
                                   "reports per plan line the command family, the behaviour signature and "
                                   "command_fidelity against the built-in library.")
    p.add_argument("--policy", required=True, help="student checkpoint (.pt / .onnx), or a shipped name: cvae, mlp")
    p.add_argument("plan", help="plan file of '<text command>: <seconds>' lines, or - for stdin; a '[family] ' "
                                "prefix names the command family scored (default: inferred from the text)")
    p.add_argument("--out", default=None, help="output .mcap file (default: <plan name>.mcap here)")
    p.add_argument("--seed", type=int, default=0, help="random seed (randomisation, pushes)")
    p.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    p.add_argument("--text-rate", type=float, default=10.0, help="text-embedding refresh rate in Hz (divides 50)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_run)

    p = sub.add_parser("replay", help="re-render a recorded rollout offscreen (MP4 or PNG frames), or summarise it")
    p.add_argument("path", help="rollout .mcap file (from lwbc run or lwbc eval)")
    p.add_argument("--out", default=None, help="video file (.mp4) or a folder for PNG frames")
    p.add_argument("--summary", action="store_true", help="print commands, duration, falls and metrics; no rendering")
    p.add_argument("--width", type=int, default=640, help="frame width in pixels")
    p.add_argument("--height", type=int, default=480, help="frame height in pixels")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default: the 50 Hz control rate)")
    p.add_argument("--max-frames", type=int, default=None, help="render at most this many frames")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_replay)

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
    p.set_defaults(handler=_view)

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
    p.set_defaults(handler=_training_report)
    p = sub.add_parser("report", help="rebuild report.md and figures of an `lwbc eval` result folder")
    p.add_argument("dir", help="result folder written by lwbc eval")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_report)

    p = sub.add_parser("compare", help="paired differences (B - A) between two result folders of one suite")
    p.add_argument("dir_a", help="baseline result folder")
    p.add_argument("dir_b", help="result folder compared against the baseline")
    p.add_argument("--out", default=None, help="where to write comparison.md / .json (default: DIR_B)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_compare)

    p = sub.add_parser("tsne", help="t-SNE of a CVAE's latent means (checkpoint, result folder or latents.npz)")
    p.add_argument("--policy", required=True, help="CVAE checkpoint, result folder or latents.npz")
    p.add_argument("--suite", default=None, help="commands suite whose commands to roll out (default: 9 built-in)")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_tsne)

    p = sub.add_parser("train", help="train policies")
    tsub = p.add_subparsers(dest="train_command", required=True, metavar="WHAT", parser_class=OneLineParser)
    t = tsub.add_parser("teacher", help="PPO motion-tracking teacher (rsl-rl) with checkpoints and exact resume")
    t.add_argument("--motions", default="builtin", help=MOTIONS_HELP_TEXT)
    t.add_argument("--out", required=True, help="run folder (TensorBoard logs, checkpoints, teacher.pt)")
    t.add_argument("--preset", choices=("paper", "tracker"), default="paper",
                   help="tracking MDP and PPO settings: the paper's (default) or the tracker formulation")
    t.add_argument("--cpu-minutes", type=float, help="stop (and save) once the run has used this much CPU time in "
                   "total (all threads, over every resume): for A/B comparisons at equal compute")
    t.add_argument("--iterations", type=int, default=1000, help="total PPO iterations of the run")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    t.add_argument("--envs", type=int, default=None, help="parallel worlds (default 64 paper, 256 tracker)")
    t.add_argument("--seed", type=int, default=0, help="random seed")
    t.add_argument("--save-interval", type=int, default=25, help="iterations between checkpoints")
    t.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    t.add_argument("--init-from", help="start this run from another run's training state (its folder or a train_*.pt): "
                   "networks, optimiser, iteration count and history carry over; PPO settings may differ")
    t.add_argument("--entropy-coef", type=float, help="PPO entropy bonus (default 0.001)")
    t.add_argument("--learning-epochs", type=int, help="PPO epochs per iteration (default 3)")
    t.add_argument("--mini-batches", type=int, help="PPO mini-batches per epoch (default 2 paper, 4 tracker)")
    t.add_argument("--torch-threads", type=int, help="threads for PPO's updates (default: every core; 1 is faster "
                   "when other work shares the cores)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(handler=_train)
    st = tsub.add_parser("student", help="DAgger distillation of a teacher into a text-conditioned CVAE / MLP student")
    st.add_argument("--teacher", required=True, help="teacher checkpoint (teacher.pt written by `lwbc train teacher`)")
    st.add_argument("--arch", default="cvae", choices=("cvae", "mlp"), help="student architecture")
    st.add_argument("--encoder", default="minilm", choices=("minilm", "clip", "hashing"), help="text encoder")
    st.add_argument("--preset", default="compact", choices=("paper", "compact"), help="width preset")
    st.add_argument("--motions", default="builtin", help="motion library file, or 'builtin'")
    st.add_argument("--out", required=True, help="run folder (TensorBoard logs, checkpoints, <arch>.pt)")
    st.add_argument("--iterations", type=int, default=1000, help="total DAgger iterations of the run")
    st.add_argument("--no-relative-tracking", action="store_true", help="track absolute positions (No-Rel ablation)")
    st.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    st.add_argument("--envs", type=int, default=64, help="parallel worlds")
    st.add_argument("--seed", type=int, default=0, help="random seed")
    st.add_argument("--save-interval", type=int, default=25, help="iterations between checkpoints")
    st.add_argument("--no-randomization", action="store_true", help="switch domain randomisation and pushes off")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.set_defaults(handler=_train_student)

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
    b.set_defaults(handler=_motion_build)
    c = msub.add_parser("check", help="feasibility of each clip: ZMP vs support, joint speed and limits, foot float")
    c.add_argument("lib", metavar="LIB", help="motion library file, or 'builtin'")
    c.add_argument("--plot", default=None, metavar="DIR", help="write one PNG per clip into DIR")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(handler=_motion_check)
    i = msub.add_parser("info", help="print a motion library's clips")
    i.add_argument("path", help="motion library file")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.set_defaults(handler=_motion_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lwbc`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except LwbcError as error:
        print(f"lwbc: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lwbc: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug, not bad input: one line here, the traceback in a log file
        log = report_internal_error(error)
        where = f"full traceback in {log}" if log else "the traceback could not be written"
        print(f"lwbc: internal error: {type(error).__name__}: {one_line(error)[:300]} ({where}; "
              "please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
