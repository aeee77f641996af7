"""``lwbc bench policy``: batch-1 inference latency of the students on one CPU thread.

Two numbers per network (randomly initialised: latency does not depend on the weights):

- ``<arch>_<preset>_p50_ms`` / ``_p99_ms``: one control step through ``StudentPolicy.act``, as
  the 50 Hz loop runs it: new proprio each step, the history sampled at 10 Hz, the command's
  embedding served from the encoder cache and, for the CVAE, mu recomputed only on the steps
  where the history (or text) changed. So one step in five runs encoder and decoder, four run
  the decoder only; p99 is the full step.
- ``<arch>_<preset>_forward_p50_ms`` / ``_p99_ms``: the whole network on every step
  (encoder, decoder, normaliser) from torch tensors: the cost of one full evaluation.

``p50_ms`` / ``p99_ms`` repeat the requested arch/preset's control-step numbers and
``ort_p50_ms`` / ``ort_p99_ms`` give the same control step through the ONNX export run by
onnxruntime with one thread (full graph every step). Every measurement warms up first, then
times ``steps`` (>= 1000) steps with ``time.perf_counter`` under ``torch.inference_mode``.
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lwbc.errors import LwbcError, choices_message
from lwbc.policies.checkpoint import make_contract, make_meta
from lwbc.policies.students import PRESET_NAMES, STUDENT_ARCHS, StudentPolicy, make_student, make_student_cfg, num_params
from lwbc.text.encoders import HashingEncoder

log = logging.getLogger(__name__)

BENCH_TEXT = "wave the right hand while walking forward"
TEXT_DIM = 384  # the default (MiniLM) embedding size; the encoder itself is not timed


def _percentiles_ms(step: Callable[[int], Any], steps: int, warmup: int) -> tuple[float, float]:
    for i in range(warmup):
        step(i)
    times = np.empty(steps)
    for i in range(steps):
        start = time.perf_counter()
        step(warmup + i)
        times[i] = time.perf_counter() - start
    p50, p99 = np.percentile(times * 1e3, [50, 99])
    return float(p50), float(p99)


def make_bench_student(arch: str, preset: str, seed: int) -> tuple[StudentPolicy, HashingEncoder]:
    """A randomly initialised student policy with a 384-d hashing encoder attached (for timing only)."""
    torch.manual_seed(seed)
    cfg = make_student_cfg(arch, preset, TEXT_DIM)
    encoder = HashingEncoder(TEXT_DIM)
    meta = make_meta(arch, cfg.to_dict(), make_contract(), encoder)
    return StudentPolicy(make_student(cfg), meta, encoder=encoder), encoder


def bench_student(arch: str, preset: str, steps: int = 1000, warmup: int = 200, seed: int = 0) -> dict[str, Any]:
    """Control-step and full-forward latency (ms) of one student at batch 1 on the current thread count."""
    policy, _ = make_bench_student(arch, preset, seed)
    rng = np.random.default_rng(seed)
    proprio = rng.standard_normal((steps + warmup, 1, 90)).astype(np.float32)
    step_p50, step_p99 = _percentiles_ms(lambda i: policy.act({"proprio": proprio[i], "text": BENCH_TEXT}),
                                         steps, warmup)
    module = policy.module
    history = torch.from_numpy(rng.standard_normal((1, 20, 90)).astype(np.float32))
    text = torch.from_numpy(policy.encoder.encode([BENCH_TEXT]))  # type: ignore[union-attr]
    obs = torch.from_numpy(proprio[:, 0])
    with torch.inference_mode():
        fwd_p50, fwd_p99 = _percentiles_ms(lambda i: module(history, text, obs[i:i + 1]), steps, warmup)
    return {"p50_ms": step_p50, "p99_ms": step_p99, "forward_p50_ms": fwd_p50, "forward_p99_ms": fwd_p99,
            "params": num_params(module)}


def bench_onnx_student(arch: str, preset: str, steps: int = 1000, warmup: int = 200, seed: int = 0) -> dict[str, Any]:
    """Control-step latency (ms) of the ONNX export run by onnxruntime on one thread."""
    from lwbc.policies.export import export_onnx
    from lwbc.policies.onnx_runtime import load_onnx_policy

    policy, encoder = make_bench_student(arch, preset, seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{arch}_{preset}.onnx"
        export_onnx(policy.module, policy.meta, path)
        onnx_policy = load_onnx_policy(path, encoder=encoder, threads=1)
        proprio = np.random.default_rng(seed).standard_normal((steps + warmup, 1, 90)).astype(np.float32)
        p50, p99 = _percentiles_ms(lambda i: onnx_policy.act({"proprio": proprio[i], "text": BENCH_TEXT}),
                                   steps, warmup)
    return {"p50_ms": p50, "p99_ms": p99}


def bench_policy(arch: str = "cvae", preset: str = "paper", steps: int = 1000, warmup: int = 200,
                 onnx: bool = True) -> dict[str, Any]:
    """Every arch x preset on one thread, plus ONNX Runtime for the requested one; the JSON-ready result."""
    if arch not in STUDENT_ARCHS:
        raise LwbcError(choices_message("arch", arch, STUDENT_ARCHS))
    if preset not in PRESET_NAMES:
        raise LwbcError(choices_message("preset", preset, PRESET_NAMES))
    if steps < 1000:
        raise LwbcError(f"steps must be >= 1000 for a stable p99, got {steps}")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        result: dict[str, Any] = {"arch": arch, "preset": preset, "threads": 1, "steps": steps,
                                  "text_dim": TEXT_DIM}
        for a in STUDENT_ARCHS:
            for p in PRESET_NAMES:
                log.info(f"timing {a} {p} ...")
                numbers = bench_student(a, p, steps, warmup)
                result.update({f"{a}_{p}_{k}": v for k, v in numbers.items()})
        for key in ("p50_ms", "p99_ms", "forward_p50_ms", "forward_p99_ms"):
            result[key] = result[f"{arch}_{preset}_{key}"]
        if onnx:
            log.info(f"timing {arch} {preset} through onnxruntime ...")
            result.update({f"ort_{k}": v for k, v in bench_onnx_student(arch, preset, steps, warmup).items()})
    finally:
        torch.set_num_threads(threads)
    return result


def policy_bench_lines(result: dict[str, Any]) -> list[str]:
    """One line per arch x preset: control-step and full-forward latency, parameter count."""
    lines = []
    for a in STUDENT_ARCHS:
        for p in PRESET_NAMES:
            c = f"{a}_{p}"
            lines.append(f"{c:13s} step p50 {result[c + '_p50_ms']:.3f} ms  p99 {result[c + '_p99_ms']:.3f} ms | "
                         f"forward p50 {result[c + '_forward_p50_ms']:.3f} ms  p99 {result[c + '_forward_p99_ms']:.3f} ms"
                         f" | {result[c + '_params']:,} params")
    return lines
