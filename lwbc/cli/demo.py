"""``lwbc demo``: build the G1, step the batched simulator with randomisation, print throughput."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` subcommand."""
    p = sub.add_parser("demo", help="build the G1, step the batched simulator, print throughput")
    p.add_argument("--envs", type=int, default=64, help="number of parallel worlds")
    p.add_argument("--seconds", type=float, default=5.0, help="wall-clock seconds to run")
    p.set_defaults(handler=lambda args: run_demo(envs=args.envs, seconds=args.seconds))


def run_demo(envs: int = 64, seconds: float = 5.0) -> int:
    """Hold the home pose in randomised worlds for ``seconds`` and print throughput."""
    from lwbc.sim import bench

    cfg = bench.demo_cfg(envs, seconds)
    print(f"building {envs} randomised G1 worlds ({cfg.num_threads} threads) ...")
    r = bench.run_demo(cfg, seconds)
    rate = r["env_steps_per_s"]
    print(f"stepped {envs} worlds x {r['steps']} control steps ({r['steps'] * r['dt_s']:.1f} s simulated each) "
          f"in {r['wall_s']:.1f} s")
    print(f"throughput: {rate:.0f} env steps/s = {rate * r['dt_s']:.1f}x real time summed over worlds")
    print(f"pelvis height: mean {r['mean_base_height_m']:.3f} m; falls (reset): {r['falls']}; pushes: {r['pushes']}; "
          f"simulator failures: {r['sim_failures']}")
    print("(holding the home pose is no balance controller: randomised worlds fall and are reset)")
    return 0
