"""``lwbc bench env|retarget|train|policy``: performance benchmarks."""

from __future__ import annotations

import argparse

from lwbc.errors import LwbcError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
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


def _bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        return run_bench_env(envs=args.envs or 64, seconds=args.seconds, threads=args.threads, as_json=args.json)
    if args.what == "retarget":
        return run_bench_retarget(as_json=args.json, include_cmu=not args.no_cmu)
    if args.what == "train":
        return run_bench_train(envs=args.envs, iterations=args.iterations, as_json=args.json,
                               preset=args.teacher_preset)
    if args.what == "policy":
        return run_bench_policy(arch=args.arch, preset=args.preset, as_json=args.json)
    raise LwbcError(f"unknown benchmark {args.what!r}; valid: env, retarget, train, policy")


def run_bench_env(envs: int = 64, seconds: float = 10.0, threads: int = 0, as_json: bool = False) -> int:
    """``lwbc bench env``: print the throughput comparison (one JSON object with ``as_json``)."""
    from lwbc.cli.output import print_json
    from lwbc.sim.bench import bench_env

    result = bench_env(envs, seconds, threads)
    if as_json:
        print_json(result)
        return 0
    print(f"{result['envs']} worlds, {result['threads']} threads, {result['substeps']} substeps per control step")
    print(f"  full control step : {result['env_steps_per_s']:10.1f} env steps/s "
          f"({result['realtime_factor']}x real time, summed over worlds)")
    print(f"  raw physics       : {result['physics_steps_per_s']:10.1f} env steps/s  ratio {result['ratio']:.3f}")
    print(f"  1 thread          : {result['env_steps_per_s_1thread']:10.1f} env steps/s")
    print(f"  2 threads         : {result['env_steps_per_s_2threads']:10.1f} env steps/s  "
          f"scaling {result['scaling_2threads']:.2f}x")
    print("  alternatives, raw physics:")
    print(f"    per-world mj_step on a Python pool : {result['threadpool_physics_steps_per_s']:10.1f} env steps/s")
    print(f"    mujoco.batch.Batch                 : {result['batch_physics_steps_per_s']:10.1f} env steps/s")
    return 0


def run_bench_retarget(as_json: bool = False, include_cmu: bool = True) -> int:
    """``lwbc bench retarget``: retargeting throughput and quality on the benchmark set."""
    from lwbc.cli.output import print_err, print_json
    from lwbc.motion.bench import CMU_ENV, bench_retarget

    print_err("retargeting the benchmark set (single-threaded)...")
    summary = bench_retarget(include_cmu)
    if as_json:
        print_json(summary)
        return 0
    for source, agg in summary["sources"].items():
        print(f"{source:8s} {agg['num_clips']:3d} clips {agg['num_frames']:6d} frames "
              f"{agg['frames_per_s']:7.0f} frames/s  mean keypoint err {agg['mean_keypoint_err_m'] * 100:.2f} cm  "
              f"max {agg['max_keypoint_err_m'] * 100:.1f} cm  slide {agg['mean_foot_slide_m_per_s']:.3f} m/s  "
              f"limit violations {agg['joint_limit_violations']}")
    print(f"total    {summary['num_clips']:3d} clips {summary['num_frames']:6d} frames "
          f"{summary['frames_per_s']:7.0f} frames/s  mean keypoint err {summary['mean_keypoint_err_m'] * 100:.2f} cm")
    print(f"CMU clips: {'included from ' + summary['cmu_dir'] if summary['cmu_included'] else 'not included'}"
          + ("" if summary["cmu_included"] or not include_cmu else f" (set {CMU_ENV} to a folder with manifest.json)"))
    for f in summary["failures"]:
        print_err(f"lwbc: skipped {f['clip']} ({f['stage']} failed): {f['error']}")
    return 0


def run_bench_train(envs: int | None = None, iterations: int = 5, as_json: bool = False,
                    preset: str = "tracker") -> int:
    """``lwbc bench train``: print the training-overhead benchmark."""
    from lwbc.cli.output import print_json
    from lwbc.train.bench import bench_train

    result = bench_train(envs=envs, iterations=iterations, preset=preset)
    if as_json:
        print_json(result)
        return 0
    print(f"full PPO iterations : {result['train_env_steps_per_s']:9.1f} env steps/s")
    print(f"task only           : {result['task_only_steps_per_s']:9.1f} env steps/s")
    print(f"simulator only      : {result['env_only_steps_per_s']:9.1f} env steps/s")
    print(f"ratio (sim share)   : {result['ratio']:.3f}   (PPO update share of an iteration: "
          f"{result['update_time_share']:.2f})")
    return 0


def run_bench_policy(arch: str = "cvae", preset: str = "paper", as_json: bool = False, steps: int = 1000,
                     warmup: int = 200, onnx: bool = True) -> int:
    """``lwbc bench policy``: every arch x preset on one thread, plus ONNX Runtime for the requested one."""
    from lwbc.cli.output import print_err, print_json
    from lwbc.policies.bench import bench_policy, policy_bench_lines

    result = bench_policy(arch, preset, steps=steps, warmup=warmup, onnx=onnx)
    for line in policy_bench_lines(result):
        print_err(line)
    if as_json:
        print_json(result)
    return 0
