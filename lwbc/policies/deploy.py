"""Deployable ONNX: the metadata a motor-control stack needs, and a torch-free driver that reads it.

``lwbc export`` writes these keys into the ONNX ``metadata_props`` (every value a string; lists
and objects as JSON), beside the full lwbc metadata under ``lwbc_meta``:

=======================  ==========================================================================
key                      value
=======================  ==========================================================================
``joint_names``          actuated joints in action order (the order of every joint vector below)
``joint_stiffness``      PD stiffness kp per joint (N m/rad) the policy was trained with
``joint_damping``        PD damping kd per joint (N m s/rad)
``joint_effort_limit``   torque limit per joint (N m); the simulator clips the PD torque there
``default_joint_pos``    the default (home) pose (rad); ``last_action`` and ``joint_pos`` inputs are relative to it
``action_scale``         rad per raw network unit
``action_offset``        ``default_joint_pos`` or ``reference_joint_pos`` (teachers: the input of that name)
``action_output``        what ``joint_pos_target`` is: absolute PD targets, offset and scale applied in the graph
``control_period_s``     seconds between two policy steps (0.02: 50 Hz)
``observation_names``    graph inputs in order
``observation_layouts``  per input its blocks ``[[name, size], ...]`` in order (``history``: of one sample)
``history``              students: input name, steps, rate, stride in control steps and how it fills
``text_encoder``         id of the text encoder (students; ``none`` for a teacher)
``text_embedding``       how the text embedding enters: an input computed outside the graph
``leg_natural_freq_hz``  the leg PD frequency the gains come from (the upper body uses 10 Hz)
=======================  ==========================================================================

Gains are those of the G1 model's actuators at the contract's leg frequency (kp = I (2 pi f)^2,
kd = 2 zeta I 2 pi f with the joint's reflected inertia I, :func:`lwbc.robot.g1.pd_gains`).

:class:`DeployedPolicy` and :func:`rollout_mujoco` use onnxruntime, numpy and MuJoCo only (no
torch), as a robot's onboard computer would: they read everything from the metadata.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError

DEPLOY_FORMAT_VERSION = 1
DEPLOY_KEYS: tuple[str, ...] = (
    "joint_names", "joint_stiffness", "joint_damping", "joint_effort_limit", "default_joint_pos", "action_scale",
    "action_offset", "action_output", "control_period_s", "observation_names", "observation_layouts", "history",
    "text_encoder", "text_embedding", "leg_natural_freq_hz", "deploy_format_version",
)
HISTORY_FILL = ("after a reset the first observation fills every slot; afterwards the newest sample is appended "
                "(oldest first, the oldest dropped) on every stride-th control step after the reset one")


def gains_for(joint_names: tuple[str, ...], leg_natural_freq_hz: float) -> tuple[list[float], list[float], list[float]]:
    """(kp, kd, effort limit) per joint, read off the G1 model's actuators built at that leg frequency."""
    from lwbc.robot.g1 import build_g1_model, make_g1_cfg

    num_dof = 29 if len(joint_names) == 29 else 27
    model = build_g1_model(make_g1_cfg(num_dof, leg_natural_freq_hz=leg_natural_freq_hz, visuals=False))
    by_joint = {model.joint(int(model.actuator_trnid[i, 0])).name: i for i in range(model.nu)}
    missing = [n for n in joint_names if n not in by_joint]
    if missing:
        raise LwbcError(f"policy joints not actuated in the G1 model: {', '.join(missing)}")
    ids = [by_joint[n] for n in joint_names]
    kp = model.actuator_gainprm[ids, 0]
    kd = -model.actuator_biasprm[ids, 2]
    effort = model.actuator_forcerange[ids, 1]
    return kp.tolist(), kd.tolist(), effort.tolist()


def deployment_metadata(meta: Mapping[str, Any], inputs: list[str]) -> dict[str, str]:
    """The deployment keys (module docstring) of a checkpoint's metadata, for graph ``inputs``."""
    from lwbc.policies.contract import contract_of

    contract = contract_of(meta)
    kp, kd, effort = gains_for(contract.joint_names, contract.leg_natural_freq_hz)
    student = meta["kind"] != "teacher"
    layouts: dict[str, Any] = {}
    for name in inputs:
        if name in ("history", "proprio"):
            layouts[name] = contract.layouts["proprio"]
        elif name == "text_emb":
            layouts[name] = [["text_embedding", int(meta["arch"]["text_dim"])]]
        elif name == "reference_joint_pos":
            layouts[name] = [["reference_joint_pos", len(contract.joint_names)]]
        else:
            layouts[name] = contract.layouts[name]
    layouts = {k: [[str(b), int(n)] for b, n in v] for k, v in layouts.items()}
    encoder = meta.get("text_encoder") or {}
    history = ({"input": "history", "steps": contract.history_steps, "rate_hz": contract.history_rate_hz,
                "stride_control_steps": contract.history_stride, "sample": "proprio", "fill": HISTORY_FILL}
               if student else None)
    text = (f"input 'text_emb' ({encoder.get('dim')} values): the embedding of the command text by encoder "
            f"{encoder.get('id')!r}, computed outside the graph (the encoder is not part of this file)"
            if student else "none: a teacher follows a reference motion, not text")
    offset = "reference_joint_pos" if contract.action_offset == "reference_joint_pos" else "default_joint_pos"
    values: dict[str, Any] = {
        "joint_names": list(contract.joint_names), "joint_stiffness": kp, "joint_damping": kd,
        "joint_effort_limit": effort, "default_joint_pos": list(contract.action_offset_rad),
        "action_scale": list(contract.action_scale), "action_offset": offset,
        "action_output": (f"joint_pos_target: absolute joint PD targets (rad) = {offset} + action_scale * raw, "
                          "computed inside the graph"),
        "control_period_s": 1.0 / contract.control_rate_hz, "observation_names": list(inputs),
        "observation_layouts": layouts, "history": history,
        "text_encoder": str(encoder.get("id", "none")) if student else "none", "text_embedding": text,
        "leg_natural_freq_hz": contract.leg_natural_freq_hz, "deploy_format_version": DEPLOY_FORMAT_VERSION,
    }
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in values.items()}


def read_deployment(onnx_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The deployment keys of an exported file, decoded (JSON values parsed)."""
    import onnxruntime as ort

    path = Path(onnx_path)
    if not path.is_file():
        raise LwbcError(f"{path}: ONNX file not found")
    props = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    missing = [k for k in DEPLOY_KEYS if k not in props]
    if missing:
        raise LwbcError(f"{path}: no deployment metadata ({', '.join(missing)} missing); re-export it with lwbc export")
    out: dict[str, Any] = {}
    for key in DEPLOY_KEYS:
        try:
            out[key] = json.loads(props[key])
        except json.JSONDecodeError:
            out[key] = props[key]
    if out["deploy_format_version"] != DEPLOY_FORMAT_VERSION:
        raise LwbcError(f"{path}: deployment metadata version {out['deploy_format_version']!r}; this lwbc reads "
                        f"version {DEPLOY_FORMAT_VERSION} (re-export it with lwbc export)")
    return out


class DeployedPolicy:
    """An exported student or teacher run from its metadata alone (onnxruntime + numpy).

    ``act(inputs)`` takes the graph's inputs by name except ``history``, which it keeps itself
    from successive ``proprio`` observations as the metadata's ``history`` entry describes.
    """

    def __init__(self, onnx_path: str | os.PathLike[str], threads: int = 1) -> None:
        import onnxruntime as ort

        self.meta = read_deployment(onnx_path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(onnx_path), sess_options=opts, providers=["CPUExecutionProvider"])
        self.inputs = list(self.meta["observation_names"])
        self.history_spec = self.meta["history"]
        self._history: np.ndarray | None = None
        self._count = 0

    def reset(self) -> None:
        """Start a new episode: the next observation refills the history."""
        self._history = None
        self._count = 0

    def _push(self, proprio: np.ndarray) -> np.ndarray:
        spec = self.history_spec
        if self._history is None:
            self._history = np.repeat(proprio[:, None, :], int(spec["steps"]), axis=1)
        elif self._count % int(spec["stride_control_steps"]) == 0:
            self._history = np.concatenate([self._history[:, 1:], proprio[:, None, :]], axis=1)
        self._count += 1
        return self._history

    def act(self, inputs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Absolute joint PD targets (N, J), float32, in ``joint_names`` order."""
        feeds = {k: np.ascontiguousarray(v, np.float32) for k, v in inputs.items() if k != "history"}
        if self.history_spec is not None:
            feeds["history"] = np.ascontiguousarray(self._push(feeds["proprio"]), np.float32)
        missing = [k for k in self.inputs if k not in feeds]
        if missing:
            raise LwbcError(f"deployed policy: inputs {', '.join(missing)} missing; it takes {', '.join(self.inputs)}")
        return self.session.run(["joint_pos_target"], {k: feeds[k] for k in self.inputs})[0]


def apply_gains(model: Any, meta: Mapping[str, Any]) -> np.ndarray:
    """Set a MuJoCo model's position actuators to the metadata's kp, kd and effort limits, matched by
    joint name; returns the actuator index of each metadata joint (action order)."""
    by_joint = {model.joint(int(model.actuator_trnid[i, 0])).name: i for i in range(model.nu)}
    missing = [n for n in meta["joint_names"] if n not in by_joint]
    if missing:
        raise LwbcError(f"the model has no actuator for joints {', '.join(missing)}")
    ids = np.array([by_joint[n] for n in meta["joint_names"]])
    kp, kd = np.asarray(meta["joint_stiffness"]), np.asarray(meta["joint_damping"])
    model.actuator_gainprm[ids, 0] = kp
    model.actuator_biasprm[ids, 0] = 0.0
    model.actuator_biasprm[ids, 1] = -kp
    model.actuator_biasprm[ids, 2] = -kd
    model.actuator_forcerange[ids] = np.stack([-np.asarray(meta["joint_effort_limit"]),
                                              np.asarray(meta["joint_effort_limit"])], axis=1)
    return ids


def proprio_observation(model: Any, data: Any, meta: Mapping[str, Any], last_targets: np.ndarray) -> np.ndarray:
    """The (1, 90) proprio observation of a MuJoCo state, in the metadata's layout and joint order."""
    names = meta["joint_names"]
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
    vadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in names])
    default = np.asarray(meta["default_joint_pos"])
    w, x, y, z = data.qpos[3:7]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    blocks = {"joint_pos": data.qpos[qadr] - default, "joint_vel": data.qvel[vadr],
              "base_lin_vel_b": rot.T @ data.qvel[:3], "base_ang_vel_b": data.qvel[3:6],
              "projected_gravity_b": rot.T @ np.array([0.0, 0.0, -1.0]), "last_action": last_targets - default}
    layout = meta["observation_layouts"]["proprio"]
    return np.concatenate([blocks[name] for name, _ in layout])[None, :].astype(np.float32)


def rollout_mujoco(onnx_path: str | os.PathLike[str], model: Any, text_emb: np.ndarray, seconds: float,
                   qpos0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Drive a MuJoCo model with an exported student for ``seconds``, from the metadata alone.

    Gains come from the metadata (:func:`apply_gains`); the model's timestep and the metadata's
    control period set the substeps. Returns per control step the ``proprio`` observations, the
    ``targets`` (action order) and the pelvis height ``base_height_m``.
    """
    import mujoco

    policy = DeployedPolicy(onnx_path)
    meta = policy.meta
    ids = apply_gains(model, meta)
    substeps = int(round(float(meta["control_period_s"]) / model.opt.timestep))
    data = mujoco.MjData(model)
    if qpos0 is not None:
        data.qpos[:] = qpos0
    elif model.nkey:
        data.qpos[:] = model.key_qpos[0]
    mujoco.mj_forward(model, data)
    last = np.asarray(meta["default_joint_pos"], np.float64)
    steps = int(round(seconds / float(meta["control_period_s"])))
    out: dict[str, list[np.ndarray]] = {"proprio": [], "targets": [], "base_height_m": []}
    emb = np.asarray(text_emb, np.float32).reshape(1, -1)
    for _ in range(steps):
        obs = proprio_observation(model, data, meta, last)
        targets = policy.act({"proprio": obs, "text_emb": emb})[0]
        data.ctrl[ids] = targets
        mujoco.mj_step(model, data, nstep=substeps)
        last = targets.astype(np.float64)
        out["proprio"].append(obs[0])
        out["targets"].append(targets)
        out["base_height_m"].append(np.array(data.qpos[2]))
    return {k: np.asarray(v) for k, v in out.items()}


__all__ = ["DEPLOY_FORMAT_VERSION", "DEPLOY_KEYS", "gains_for", "deployment_metadata", "read_deployment",
           "DeployedPolicy", "apply_gains", "proprio_observation", "rollout_mujoco"]
