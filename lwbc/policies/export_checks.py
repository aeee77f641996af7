"""The checks ``lwbc export`` makes before any work, in a module that loads neither torch nor onnx.

:mod:`lwbc.policies.export` imports torch and rsl-rl (several seconds); the command line runs
:func:`check_export_args` first, so a bad output path is refused at once.
"""

from __future__ import annotations

from pathlib import Path

from lwbc.errors import LwbcError

OUTPUTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("--onnx", "onnx_path", (".onnx",)), ("--rsl-rl", "rsl_rl_path", (".pt",)), ("--mjcf", "mjcf_path", (".xml",)))
"""Each output option, its argument name and the suffixes it accepts."""


def check_export_args(policy: str | None, onnx_path: str | None = None, rsl_rl_path: str | None = None,
                      mjcf_path: str | None = None) -> Path | None:
    """Something to export, an existing checkpoint when one is needed, and outputs that replace
    neither the checkpoint nor an unrelated file (:func:`lwbc.outputs.check_output_file`); returns
    the checkpoint's path (None without ``policy``)."""
    from lwbc.outputs import check_output_file
    from lwbc.policies.checkpoint import resolve_checkpoint

    if not (onnx_path or rsl_rl_path or mjcf_path):
        raise LwbcError("nothing to export: give --onnx OUT.onnx, --rsl-rl OUT.pt and/or --mjcf OUT.xml")
    if (onnx_path or rsl_rl_path) and not policy:
        raise LwbcError("--onnx and --rsl-rl need --policy CKPT")
    source = resolve_checkpoint(policy) if policy else None
    given = {"onnx_path": onnx_path, "rsl_rl_path": rsl_rl_path, "mjcf_path": mjcf_path}
    for flag, name, suffixes in OUTPUTS:
        if given[name]:  # never overwrite the checkpoint being exported or an unrelated file
            check_output_file(given[name], flag, suffixes, inputs=[source])
    return source


__all__ = ["OUTPUTS", "check_export_args"]
