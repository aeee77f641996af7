"""Exported ONNX policies at run time: the lwbc metadata of a file, and the student / teacher it holds,
run by onnxruntime (written by :mod:`lwbc.policies.export`)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.policies.contract import check_contract, contract_of
from lwbc.policies.students import StudentPolicyBase
from lwbc.policies.teacher import TeacherPolicyBase
from lwbc.text.encoders import TextEncoder

META_PROP = "lwbc_meta"
"""The ONNX metadata property holding the checkpoint metadata as JSON."""


def _residual(meta: Mapping[str, Any]) -> bool:
    return meta["kind"] == "teacher" and contract_of(meta).action_offset == "reference_joint_pos"


def io_names(meta: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """(input names, output names) of the exported graph for a checkpoint kind."""
    if meta["kind"] == "teacher":
        inputs = ["teacher_state", "reference"] + (["reference_joint_pos"] if _residual(meta) else [])
        return inputs, ["joint_pos_target"]
    outputs = ["joint_pos_target", "latent"] if meta["kind"] == "cvae" else ["joint_pos_target"]
    return ["history", "text_emb", "proprio"], outputs


def open_session(path: Path, threads: int) -> Any:
    """An onnxruntime CPU session of ``path`` with ``threads`` intra-op threads."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])


def read_onnx_meta(onnx_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The lwbc metadata stored in an exported ONNX file."""
    path = Path(onnx_path)
    if not path.is_file():
        raise LwbcError(f"{path}: ONNX file not found")
    try:
        props = open_session(path, threads=1).get_modelmeta().custom_metadata_map
    except Exception as err:  # onnxruntime raises its own exception types for unreadable files
        raise LwbcError(f"{path}: onnxruntime could not load it ({str(err).splitlines()[0][:200]})") from err
    if META_PROP not in props:
        raise LwbcError(f"{path}: not an lwbc export (no {META_PROP!r} in metadata_props; found: "
                        f"{', '.join(props) or 'none'})")
    meta = json.loads(props[META_PROP])
    meta["source"] = str(path)
    return meta


class OnnxStudentPolicy(StudentPolicyBase):
    """An exported CVAE / MLP student run by onnxruntime (full graph every step)."""

    def __init__(self, onnx_path: str | os.PathLike[str], encoder: TextEncoder | None = None, threads: int = 1) -> None:
        super().__init__(read_onnx_meta(onnx_path), encoder)
        self.session = open_session(Path(onnx_path), threads)
        self._outputs = io_names(self.meta)[1]

    def _infer(self, history: np.ndarray, text_emb: np.ndarray, proprio: np.ndarray,
               changed: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        feeds = {"history": np.ascontiguousarray(history), "text_emb": np.ascontiguousarray(text_emb, np.float32),
                 "proprio": proprio}
        out = self.session.run(self._outputs, feeds)
        return out[0], (out[1] if len(out) > 1 else None)


class OnnxTeacherPolicy(TeacherPolicyBase):
    """An exported teacher run by onnxruntime."""

    def __init__(self, onnx_path: str | os.PathLike[str], threads: int = 1) -> None:
        super().__init__(read_onnx_meta(onnx_path))
        self.session = open_session(Path(onnx_path), threads)

    def _infer(self, teacher_state: np.ndarray, reference: np.ndarray,
               reference_joint_pos: np.ndarray | None = None) -> np.ndarray:
        feeds = {"teacher_state": teacher_state, "reference": reference}
        if reference_joint_pos is not None:
            feeds["reference_joint_pos"] = reference_joint_pos
        return self.session.run(["joint_pos_target"], feeds)[0]


def load_onnx_policy(onnx_path: str | os.PathLike[str], encoder: TextEncoder | None = None,
                     threads: int = 1) -> OnnxStudentPolicy | OnnxTeacherPolicy:
    """An exported file as a Policy of its kind."""
    meta = read_onnx_meta(onnx_path)
    check_contract(meta)
    if meta["kind"] == "teacher":
        if encoder is not None:
            raise LwbcError(f"{onnx_path}: the teacher takes no text encoder")
        return OnnxTeacherPolicy(onnx_path, threads)
    return OnnxStudentPolicy(onnx_path, encoder, threads)


__all__ = ["META_PROP", "io_names", "open_session", "read_onnx_meta", "OnnxStudentPolicy", "OnnxTeacherPolicy",
           "load_onnx_policy"]
