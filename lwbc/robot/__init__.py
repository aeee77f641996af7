"""The Unitree G1: parameter table, configuration and PD gains, MjSpec model builder, joint order, external MJCF."""

from lwbc.robot.g1 import G1Cfg, build_g1_model, build_g1_spec, make_g1_cfg

__all__ = ["G1Cfg", "build_g1_model", "build_g1_spec", "make_g1_cfg"]
