"""``lwbc export``: deployable ONNX, a teacher in rsl-rl's checkpoint layout, the sim2sim variant G1 as MJCF."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    p = sub.add_parser("export", help="export a policy to deployable ONNX (checked against torch) or rsl-rl's "
                       "checkpoint layout; write the sim2sim variant G1 as MJCF")
    p.add_argument("--policy", default=None, help="checkpoint file, or a shipped name: teacher, cvae, mlp")
    p.add_argument("--state", default=None, help="a teacher training state (train_*.pt, or a run folder for its "
                   "newest): write its actor as a policy checkpoint (--checkpoint)")
    p.add_argument("--checkpoint", default=None, help="[--state] output .pt policy checkpoint (for --policy, "
                   "`lwbc eval`, `lwbc train student --teacher`)")
    p.add_argument("--onnx", default=None, help="output .onnx file (deployment metadata included)")
    p.add_argument("--rsl-rl", default=None, help="[teacher] output .pt that rsl-rl's OnPolicyRunner.load reads")
    p.add_argument("--mjcf", default=None, help="output .xml: the variant G1 (other masses, friction, collision "
                   "geometry, joint order) for `lwbc eval --mjcf`")
    p.add_argument("--variant-seed", type=int, default=0, help="[--mjcf] seed of the variant's perturbations")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_export(policy=args.policy, onnx_path=args.onnx, as_json=args.json,
                                                   rsl_rl_path=args.rsl_rl, mjcf_path=args.mjcf,
                                                   variant_seed=args.variant_seed, state=args.state,
                                                   checkpoint_path=args.checkpoint))


def run_export(policy: str | None, onnx_path: str | None = None, as_json: bool = False,
               rsl_rl_path: str | None = None, mjcf_path: str | None = None, variant_seed: int = 0,
               state: str | None = None, checkpoint_path: str | None = None) -> int:
    """Write the requested files (what each holds goes to stderr); one JSON object with ``as_json``."""
    from lwbc.errors import LwbcError
    from lwbc.policies.export_checks import check_export_args

    if (state is None) != (checkpoint_path is None):
        raise LwbcError("--state and --checkpoint go together: the training state and the policy checkpoint "
                        "to write from it")
    if state is not None and policy is not None:
        raise LwbcError("give --state or --policy, not both (with --state the exported checkpoint is the policy)")
    if state is not None:
        if onnx_path or rsl_rl_path or mjcf_path:
            raise LwbcError("--state writes a policy checkpoint only; export that checkpoint with --policy")
        from lwbc.train.snapshot import export_teacher_state

        return _emit({"teacher_checkpoint": export_teacher_state(state, checkpoint_path)}, as_json)
    check_export_args(policy, onnx_path, rsl_rl_path, mjcf_path)  # before torch loads (seconds)
    from lwbc.policies.export import export_files

    return _emit(export_files(policy, onnx_path, rsl_rl_path=rsl_rl_path, mjcf_path=mjcf_path,
                              variant_seed=variant_seed), as_json)


def _emit(result: dict, as_json: bool) -> int:
    from lwbc.cli.output import print_json

    if as_json:
        print_json(result)
    else:
        snapshot = result.get("teacher_checkpoint")
        if snapshot:
            print(f"wrote {snapshot['checkpoint']}: the actor of {snapshot['state']} (iteration {snapshot['iteration']})")
    return 0
