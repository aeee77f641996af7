"""Open a policy file once: a checkpoint (or a shipped name) or an ONNX export, as a :class:`Policy`."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from lwbc.errors import LwbcError
from lwbc.policies.checkpoint import read_checkpoint
from lwbc.policies.contract import Policy, check_contract
from lwbc.policies.students import CvaeStudent, MlpStudent, StudentCfg
from lwbc.policies.teacher import TeacherActor, TeacherCfg

if TYPE_CHECKING:
    import torch

    from lwbc.text.encoders import TextEncoder


def build_module(meta: Mapping[str, Any], state_dict: Mapping[str, torch.Tensor] | None = None) -> torch.nn.Module:
    """Rebuild the network described by ``meta`` (and load ``state_dict`` strictly), in eval mode."""
    source = f"{meta.get('source', 'checkpoint')}: arch"
    module: torch.nn.Module
    if meta["kind"] == "teacher":
        module = TeacherActor(TeacherCfg.from_dict(meta["arch"], source))
    else:
        cfg = StudentCfg.from_dict(meta["arch"], source)
        if cfg.arch != meta["kind"]:
            raise LwbcError(f"{source}: arch {cfg.arch!r} does not match kind {meta['kind']!r}")
        module = CvaeStudent(cfg) if cfg.arch == "cvae" else MlpStudent(cfg)
    if state_dict is not None:
        try:
            module.load_state_dict(state_dict, strict=True)
        except RuntimeError as err:
            raise LwbcError(f"{meta.get('source', 'checkpoint')}: weights do not fit the described "
                            f"network ({str(err).splitlines()[0][:300]})") from err
    return module.eval()


def load_policy(path_or_name: str | os.PathLike[str], encoder: TextEncoder | None = None) -> Policy:
    """Load a checkpoint (or a shipped name, or an ``.onnx`` export) as a :class:`Policy`.

    ``encoder`` (students only) lets ``act`` take ``obs["text"]``; it must match the checkpoint.
    """
    if str(path_or_name).endswith(".onnx"):
        from lwbc.policies.onnx_runtime import load_onnx_policy

        return load_onnx_policy(path_or_name, encoder=encoder)
    return policy_from_checkpoint(*read_checkpoint(path_or_name), encoder=encoder)


def policy_from_checkpoint(meta: Mapping[str, Any], state: Mapping[str, torch.Tensor],
                           encoder: TextEncoder | None = None) -> Policy:
    """The :class:`Policy` of a checkpoint already read (:func:`lwbc.policies.checkpoint.read_checkpoint`),
    so a caller that checked its metadata does not read the file again."""
    check_contract(meta)
    module = build_module(meta, state)
    if meta["kind"] == "teacher":
        from lwbc.policies.teacher import TeacherPolicy

        if encoder is not None:
            raise LwbcError(f"{meta['source']}: the teacher takes no text encoder")
        return TeacherPolicy(module, meta)
    from lwbc.policies.students import StudentPolicy

    return StudentPolicy(module, meta, encoder=encoder)


__all__ = ["build_module", "load_policy", "policy_from_checkpoint"]
