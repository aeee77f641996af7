"""Self-describing policy checkpoints: the file format (written and read here), carrying the
observation/action contract of :mod:`lwbc.policies.contract` (its names are re-exported here).

A checkpoint is a ``torch.save`` of a dict holding only tensors and one JSON string::

    {"lwbc_meta_json": "<json>", "state_dict": {name: tensor, ...}}

so ``torch.load(weights_only=True)`` reads it and nothing is unpickled. The metadata holds
everything needed to rebuild and drive the network without any training code:

- ``format_version`` (:data:`FORMAT_VERSION`), ``kind`` (teacher / cvae / mlp), ``created_by``;
- ``arch``: the network config (widths, latent size, preset, input sizes), see
  :mod:`lwbc.policies.students` and :mod:`lwbc.policies.teacher`;
- ``contract``: actuated joint names in order, observation layouts (block names and sizes),
  control rate, history rate and length, action offset (home pose) and scale;
- ``text_encoder``: ``{"id", "dim"}`` for students, ``null`` for the teacher;
- ``train_config``: the training configuration dict (free-form JSON).

Actions: every network outputs raw actions ``a``; the joint PD targets are
``offset + action_scale * a`` (:meth:`PolicyContract.to_targets`), where the offset is
``action_offset_rad`` (the home pose; students) or, when ``action_offset`` is
``"reference_joint_pos"`` (the tracking teacher), the reference joint angles of the next control
step, which the caller then passes as the ``reference_joint_pos`` input.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import lwbc
from lwbc.errors import LwbcError, choices_message, short_reason
from lwbc.policies.contract import (
    DEFAULT_ACTION_SCALE, Policy, PolicyContract, check_keys, contract_of, make_contract,
)

if TYPE_CHECKING:
    import torch

    from lwbc.text.encoders import TextEncoder

FORMAT_VERSION = 1
KINDS: tuple[str, ...] = ("teacher", "cvae", "mlp")
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "assets" / "checkpoints"
META_KEY = "lwbc_meta_json"
def make_meta(kind: str, arch: Mapping[str, Any], contract: PolicyContract,
              text_encoder: Mapping[str, Any] | TextEncoder | None = None,
              train_config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Checkpoint metadata for a network of ``kind`` with config dict ``arch``."""
    if kind not in KINDS:
        raise LwbcError(choices_message("policy kind", kind, KINDS))
    if text_encoder is not None and not isinstance(text_encoder, Mapping):
        text_encoder = text_encoder.describe()
    if kind == "teacher" and text_encoder is not None:
        raise LwbcError("a teacher checkpoint takes no text encoder")
    if kind != "teacher":
        if text_encoder is None:
            raise LwbcError(f"a {kind} checkpoint needs the text encoder's id and dim")
        if int(text_encoder["dim"]) != int(arch["text_dim"]):
            raise LwbcError(f"text encoder {text_encoder['id']!r} is {text_encoder['dim']}-d but the "
                            f"{kind} network takes {arch['text_dim']}-d embeddings")
    return {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "created_by": f"lwbc {lwbc.__version__}",
        "arch": dict(arch),
        "contract": contract.to_dict(),
        "text_encoder": None if text_encoder is None else {"id": str(text_encoder["id"]),
                                                           "dim": int(text_encoder["dim"])},
        "train_config": dict(train_config or {}),
    }


def save_checkpoint(path: str | os.PathLike[str], module: torch.nn.Module, meta: Mapping[str, Any]) -> Path:
    """Write ``module``'s tensors and ``meta`` (from :func:`make_meta`); the arch must match the module."""
    import torch

    module_arch = module.cfg.to_dict()  # type: ignore[operator,union-attr]
    if meta.get("kind") != getattr(module, "kind", None) or dict(meta.get("arch", {})) != module_arch:
        raise LwbcError(f"checkpoint metadata (kind {meta.get('kind')!r}) does not describe the module "
                        f"(kind {getattr(module, 'kind', None)!r}, arch {module_arch})")
    text = json.dumps(dict(meta), sort_keys=True)
    state = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({META_KEY: text, "state_dict": state}, path)
    return path


def shipped_names() -> list[str]:
    """Names of the checkpoints shipped in ``lwbc/assets/checkpoints`` (may be empty)."""
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.pt")) if SHIPPED_DIR.is_dir() else []


def resolve_checkpoint(path_or_name: str | os.PathLike[str]) -> Path:
    """A file path, or a shipped name (teacher / cvae / mlp) mapped to its asset file."""
    path = Path(path_or_name)
    if path.exists():
        return path
    if str(path_or_name) in KINDS:
        shipped = SHIPPED_DIR / f"{path_or_name}.pt"
        if shipped.is_file():
            return shipped
        found = shipped_names()
        raise LwbcError(f"no shipped checkpoint {str(path_or_name)!r} in {SHIPPED_DIR}; shipped: "
                        f"{', '.join(found) if found else 'none yet'} (pass a checkpoint file path instead)")
    raise LwbcError(f"{path}: checkpoint file not found (or use a shipped name: {', '.join(KINDS)})")


def read_checkpoint(path_or_name: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """``(meta, state_dict)`` of a checkpoint file; ``meta["source"]`` is the file it came from."""
    import torch

    path = resolve_checkpoint(path_or_name)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # weights_only unpickling of arbitrary bytes raises many kinds (IndexError, ...)
        raise LwbcError(f"{path}: not an lwbc checkpoint (torch could not read it: {short_reason(err)})") from err
    if not isinstance(blob, dict) or META_KEY not in blob or "state_dict" not in blob:
        raise LwbcError(f"{path}: not an lwbc checkpoint (no {META_KEY!r} / 'state_dict' entries)")
    try:
        meta = json.loads(blob[META_KEY])
    except (TypeError, json.JSONDecodeError) as err:
        raise LwbcError(f"{path}: checkpoint metadata is not valid JSON ({err})") from err
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise LwbcError(f"{path}: checkpoint format version {version!r} (written by "
                        f"{meta.get('created_by', 'unknown')}) cannot be read by lwbc {lwbc.__version__}, "
                        f"which reads format version {FORMAT_VERSION}")
    if meta.get("kind") not in KINDS:
        raise LwbcError(f"{path}: " + choices_message("policy kind", meta.get("kind"), KINDS))
    meta["source"] = str(path)
    return meta, blob["state_dict"]


__all__ = [
    "FORMAT_VERSION", "KINDS", "SHIPPED_DIR", "DEFAULT_ACTION_SCALE", "PolicyContract", "make_contract",
    "Policy", "make_meta", "save_checkpoint", "read_checkpoint", "resolve_checkpoint", "shipped_names",
    "contract_of", "check_keys",
]
