"""The Unitree G1: parameter table, MjSpec model builder, joint order and mirror map."""

from lwbc.robot.g1 import G1Cfg, build_g1_model, build_g1_spec, make_g1_cfg

__all__ = ["G1Cfg", "build_g1_model", "build_g1_spec", "make_g1_cfg"]
