"""ONNX export (``lwbc export``) with a parity check, and ONNX files as Policies.

The exported graph computes joint PD targets directly (normaliser, network and the contract's
``home + scale * raw`` inside), at the inference setting (CVAE: z = mu). Inputs and outputs,
all float32 with a dynamic batch axis:

- teacher: ``teacher_state`` (B, 175), ``reference`` (B, 141) and, for a residual teacher
  (contract ``action_offset`` = ``reference_joint_pos``), ``reference_joint_pos`` (B, 27), the
  reference angles of the next control step -> ``joint_pos_target`` (B, 27)
- students: ``history`` (B, 20, 90), ``text_emb`` (B, D), ``proprio`` (B, 90) ->
  ``joint_pos_target`` (B, 27), and for the CVAE also ``latent`` (B, 128) (mu)

The checkpoint metadata (contract, arch, text encoder) is stored as JSON under the
``lwbc_meta`` key of the ONNX ``metadata_props``, so the file alone is a complete policy; the
deployment keys beside it (joint names in action order, stiffness, damping, default pose, action
scale, control period, observation names and layouts, text encoder) are listed in
:mod:`lwbc.policies.deploy`, whose driver runs a file with onnxruntime and numpy alone.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from lwbc.errors import LwbcError
from lwbc.policies.checkpoint import read_checkpoint
from lwbc.policies.contract import contract_of
from lwbc.policies.loading import build_module
from lwbc.policies.onnx_runtime import META_PROP, _residual, io_names, open_session
from lwbc.policies.teacher import teacher_obs_slices

log = logging.getLogger(__name__)

OPSET = 18
PARITY_TOL = 1e-5



class _TargetsGraph(nn.Module):
    """The network plus the contract's affine map to joint targets: what goes into the ONNX graph."""

    def __init__(self, module: nn.Module, meta: Mapping[str, Any]) -> None:
        super().__init__()
        contract = contract_of(meta)
        self.net = module
        self.register_buffer("offset", torch.tensor(contract.action_offset_rad, dtype=torch.float32))
        self.register_buffer("scale", torch.tensor(contract.action_scale, dtype=torch.float32))


class _TeacherGraph(_TargetsGraph):
    def forward(self, teacher_state: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return self.offset + self.scale * self.net(teacher_state, reference)


class _ResidualTeacherGraph(_TargetsGraph):
    def forward(self, teacher_state: torch.Tensor, reference: torch.Tensor,
                reference_joint_pos: torch.Tensor) -> torch.Tensor:
        return reference_joint_pos + self.scale * self.net(teacher_state, reference)


class _MlpGraph(_TargetsGraph):
    def forward(self, history: torch.Tensor, text_emb: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        return self.offset + self.scale * self.net(history, text_emb, proprio)


class _CvaeGraph(_TargetsGraph):
    def forward(self, history: torch.Tensor, text_emb: torch.Tensor,
                proprio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu = self.net.encode_mean(history, text_emb)
        return self.offset + self.scale * self.net.decode(mu, proprio), mu


_GRAPHS: dict[str, type[_TargetsGraph]] = {"teacher": _TeacherGraph, "mlp": _MlpGraph, "cvae": _CvaeGraph}


def example_inputs(meta: Mapping[str, Any], batch: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Random float32 inputs of the right shapes (text embeddings unit length, as encoders give)."""
    rng = np.random.default_rng(seed)
    arch = meta["arch"]
    if meta["kind"] == "teacher":
        shapes = {"teacher_state": (batch, arch["state_dim"]), "reference": (batch, arch["reference_dim"])}
        if _residual(meta):
            shapes["reference_joint_pos"] = (batch, len(contract_of(meta).joint_names))
    else:
        shapes = {"history": (batch, arch["history_steps"], arch["obs_dim"]),
                  "text_emb": (batch, arch["text_dim"]), "proprio": (batch, arch["obs_dim"])}
    out = {k: rng.standard_normal(s).astype(np.float32) for k, s in shapes.items()}
    if "text_emb" in out:
        out["text_emb"] /= np.linalg.norm(out["text_emb"], axis=1, keepdims=True)
    return out


def scale_to_normaliser(module: nn.Module, meta: Mapping[str, Any], sample: dict[str, np.ndarray]) -> None:
    """Redraw the observation inputs around the network's own normaliser statistics (mean + std x
    N(0, 1)), in place: standard-normal raw observations sit hundreds of standard deviations from
    what a trained network ever sees on near-constant dims, and the parity check should test the
    inputs a policy meets, not float32 round-off amplified a thousandfold."""
    norm = getattr(module, "obs_normalizer", None)
    if norm is None or not hasattr(norm, "_mean"):
        return
    mean, std = norm._mean.detach().numpy().reshape(-1), norm._std.detach().numpy().reshape(-1)
    if meta["kind"] == "teacher":
        for key, part in teacher_obs_slices(int(meta["arch"]["state_dim"])).items():
            sample[key] = (mean[part] + std[part] * sample[key]).astype(np.float32)
        return
    for key in ("history", "proprio"):
        sample[key] = (mean + std * sample[key]).astype(np.float32)


def export_onnx(module: nn.Module, meta: Mapping[str, Any], onnx_path: str | os.PathLike[str],
                batch: int = 8, seed: int = 0) -> dict[str, Any]:
    """Write ``module`` as ONNX with ``meta`` attached; raise unless onnxruntime matches torch within 1e-5."""
    import onnx

    from lwbc.policies.deploy import deployment_metadata

    path = writable_path(onnx_path, "ONNX file")
    graph = (_ResidualTeacherGraph if _residual(meta) else _GRAPHS[meta["kind"]])(module, meta).eval()
    inputs, outputs = io_names(meta)
    sample = example_inputs(meta, batch, seed)
    scale_to_normaliser(module, meta, sample)
    args = tuple(torch.from_numpy(sample[k]) for k in inputs)
    dim = torch.export.Dim("batch", min=1, max=1 << 16)
    # The exporter warns that all inputs share one batch-axis name: that is intended.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            torch.onnx.export(graph, args, str(path), input_names=inputs, output_names=outputs,
                              opset_version=OPSET, dynamo=True, external_data=False, verbose=False,
                              dynamic_shapes={k: {0: dim} for k in inputs})
        except Exception as err:  # the exporter raises many types; the first line says enough
            raise LwbcError(f"{path}: ONNX export failed: {str(err).splitlines()[0][:300]}") from err
    model = onnx.load(str(path))
    meta_json = json.dumps({k: v for k, v in meta.items() if k != "source"}, sort_keys=True)
    props = {META_PROP: meta_json, "lwbc_kind": str(meta["kind"]), "lwbc_format_version": str(meta["format_version"]),
             **deployment_metadata(meta, inputs)}
    for key, value in props.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))

    with torch.inference_mode():
        expected = graph(*args)
    expected = expected if isinstance(expected, tuple) else (expected,)
    got = open_session(path, threads=1).run(outputs, {k: sample[k] for k in inputs})
    diff = max(float(np.max(np.abs(g - e.numpy()))) for g, e in zip(got, expected))
    if not diff <= PARITY_TOL:
        raise LwbcError(f"{path}: onnxruntime differs from torch by {diff:.3g} (> {PARITY_TOL:g}) on random inputs; "
                        "the export is not trustworthy")
    return {"onnx": str(path), "kind": meta["kind"], "opset": OPSET, "inputs": inputs, "outputs": outputs,
            "max_abs_diff": diff, "size_bytes": path.stat().st_size, "metadata_keys": sorted(props)}


def writable_path(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` once its folder exists and a file can be created there; else one clear error."""
    out = Path(path)
    if out.is_dir():
        raise LwbcError(f"{out}: is a folder; give the {what}'s file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        existed = out.exists()
        with open(out, "ab"):
            pass
        if not existed:
            out.unlink()
    except OSError as err:
        raise LwbcError(f"{out}: cannot write the {what} here ({err.strerror or err})") from err
    return out


def _describe(result: Mapping[str, Any]) -> str:
    """What an ONNX export wrote, for the terminal."""
    from lwbc.policies.deploy import read_deployment

    dep = read_deployment(result["onnx"])
    kp, kd = np.asarray(dep["joint_stiffness"]), np.asarray(dep["joint_damping"])
    lines = [f"  inputs  {', '.join(result['inputs'])}; outputs {', '.join(result['outputs'])}",
             f"  joints  {len(dep['joint_names'])} in action order ({dep['joint_names'][0]} .. {dep['joint_names'][-1]})",
             f"  gains   kp {kp.min():.1f}..{kp.max():.1f} N m/rad, kd {kd.min():.2f}..{kd.max():.2f} N m s/rad "
             f"(legs at {dep['leg_natural_freq_hz']:g} Hz)",
             f"  control period {dep['control_period_s']:g} s; action offset {dep['action_offset']}",
             f"  text    {dep['text_embedding']}",
             f"  metadata keys: {', '.join(result['metadata_keys'])}"]
    return "\n".join(lines)


def export_files(policy: str | None, onnx_path: str | None = None, rsl_rl_path: str | None = None,
                 mjcf_path: str | None = None, variant_seed: int = 0) -> dict[str, Any]:
    """``lwbc export``: ONNX (``--onnx``, parity-checked), an rsl-rl checkpoint (``--rsl-rl``) and/or the
    G1 as MJCF (``--mjcf``: the sim2sim variant); reports what each file holds (progress log) and
    returns it."""
    from lwbc.policies.export_checks import check_export_args

    check_export_args(policy, onnx_path, rsl_rl_path, mjcf_path)  # before any work
    result: dict[str, Any] = {}
    if mjcf_path:
        from lwbc.robot.variant import write_variant_mjcf

        result["mjcf"] = write_variant_mjcf(writable_path(mjcf_path, "MJCF file"), seed=variant_seed)
        log.info(f"wrote the sim2sim variant G1 -> {mjcf_path} ({result['mjcf']['changes']})")
    if onnx_path or rsl_rl_path:
        if not policy:
            raise LwbcError("--onnx and --rsl-rl need --policy CKPT")
        meta, state = read_checkpoint(policy)
        result["policy"] = meta["source"]
        if onnx_path:
            onnx_result = export_onnx(build_module(meta, state), meta, onnx_path)
            log.info(f"exported {meta['kind']} {meta['source']} -> {onnx_result['onnx']} (opset {OPSET}); onnxruntime "
                     f"vs torch max abs diff {onnx_result['max_abs_diff']:.2e}\n{_describe(onnx_result)}")
            result.update(onnx_result)
        if rsl_rl_path:
            from lwbc.policies.rsl_rl_export import export_rsl_rl

            rsl = export_rsl_rl(meta, state, writable_path(rsl_rl_path, "rsl-rl checkpoint"))
            log.info(f"exported {meta['source']} -> {rsl['rsl_rl']} in rsl-rl's OnPolicyRunner layout "
                     f"(keys {', '.join(rsl['keys'])}; {rsl['note']})")
            result["rsl_rl"] = rsl
    return result
