"""``lwbc info``: the G1 model summary (DoF, actuated joints in order, mass, height, rates)."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``info`` subcommand."""
    p = sub.add_parser("info", help="print the G1 model summary")
    p.add_argument("--dof", type=int, default=27, choices=(27, 29), help="27 (paper) or 29 actuated joints")
    p.add_argument("--mjcf", default=None, help="validate and summarise an external G1 MJCF instead")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=lambda args: run_info(num_dof=args.dof, mjcf=args.mjcf, as_json=args.json))


def run_info(num_dof: int = 27, mjcf: str | None = None, as_json: bool = False) -> int:
    """Print the model summary as a table or as one JSON object."""
    from lwbc.cli.output import print_json
    from lwbc.robot.g1 import build_g1_model, make_g1_cfg
    from lwbc.robot.info import load_external_mjcf, model_summary

    cfg = make_g1_cfg(num_dof)
    model = load_external_mjcf(mjcf, cfg) if mjcf else build_g1_model(cfg)
    summary = model_summary(model, cfg)
    if as_json:
        print_json(summary)
        return 0
    out = sys.stdout
    out.write(f"model            {summary['model']}\n")
    out.write(f"degrees of freedom {summary['num_dof']} (+6 floating base)\n")
    out.write(f"actuated joints  {summary['num_actuated']}\n")
    for i, name in enumerate(summary["actuated_joints"]):
        out.write(f"  {i:2d}  {name}\n")
    out.write(f"links            {summary['num_bodies']}\n")
    out.write(f"total mass       {summary['total_mass_kg']:.3f} kg\n")
    if summary["standing_height_m"] is not None:
        out.write(f"standing height  {summary['standing_height_m']:.3f} m (pelvis, home pose)\n")
    out.write(f"physics          {summary['physics_hz']:.0f} Hz (timestep {summary['timestep_s']} s)\n")
    out.write(f"control          {summary['control_hz']:.0f} Hz ({summary['substeps']} substeps)\n")
    return 0
