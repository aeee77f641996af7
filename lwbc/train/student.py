"""DAgger distillation of the language-conditioned students (CVAE or MLP) from the teacher.

One iteration follows the paper's five steps:

1. **Collect.** ``steps_per_iteration`` control steps in every world of a :class:`TrackingTask`
   (randomisation and pushes as for the teacher) with the *student* acting
   (``task.step_targets``). Each world follows a clip under one of its captions, drawn at random
   and re-drawn at every reset (clips without captions use their name, underscores as spaces).
   The student sees only its proprio history (20 x 90 at 10 Hz, :class:`HistoryBuffer`, reset
   per world), the current o_t and the caption's embedding (encoded once, up front). At
   deployment and here the CVAE acts on z = mu.
2. **Label.** The teacher acts on the privileged observation of every visited state; its
   residual becomes absolute targets via ``task.targets_from_action``.
3. **Aggregate.** (student inputs, teacher action) pairs go to a FIFO
   :class:`~lwbc.train.buffer.ExperienceBuffer` (paper 1024 x 512 rows; here ``buffer_capacity``).
   Captions are stored as indices into the embedding table, not as vectors.
4. **Loss.** ``||a_T - a_S||^2 + lambda_KL * KL(q(z | history, text) || N(0, I))`` for the
   CVAE (``forward_train``: z sampled by reparameterisation), the plain squared error for the
   MLP; the squared norm sums over the 27 joints and averages over the batch. Actions are
   compared in the students' raw (normalised) action space, where 1 unit = ``action_scale``
   (0.25 rad) from home: the network's own output scale, so the loss does not depend on the
   contract's scale; ``action_err_rad`` reports the same error in radians.
5. **Update.** One epoch over the buffer's current contents per iteration (or
   ``updates_per_iteration`` random batches of it), Adam, gradient clipping; then collection continues with the updated student. The paper uses batches of
   1024 x 64 at a learning rate of 1e-5 for 10k iterations on 1024 worlds; the CPU defaults
   (``make_student_train_cfg``) use batches of 1024 and 3e-4, since a CPU run makes far fewer,
   much smaller updates. The proprio normaliser (inside the network) is fitted on every
   collected o_t.

Optionally a beta-mixture (``beta_start``, decaying linearly to 0 over ``beta_iterations``):
in each world and step the teacher's targets are applied instead with probability beta. It is
off by default (the paper steps the environment with the student only).

**Relative tracking** (paper, step 4): before each step ``task.ref_offset_w`` re-anchors the
teacher's reference to the student's own displacement over the last ``relative_window_s``
(:class:`~lwbc.train.relative.RelativeTracker`). ``relative_tracking=False`` is the paper's
No-Rel ablation.

**Exact resume.** A training state holds the network, the optimiser, the iteration, torch's and
numpy's random streams, the task (``task.get_state``: simulators, episodes, curriculum), the
per-world history, captions and relative-tracking windows, and the experience buffer: a resumed
run continues bit for bit. Only the newest ``keep_checkpoints`` states are kept (the buffer makes
them large).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lwbc.errors import LwbcError
from lwbc.policies.activations import use_fast_elu
from lwbc.policies.checkpoint import make_contract, make_meta, read_checkpoint, save_checkpoint
from lwbc.policies.contract import check_contract
from lwbc.policies.loading import build_module
from lwbc.policies.students import (
    CvaeStudent,
    kl_divergence,
    make_student,
    make_student_cfg,
)
from lwbc.policies.teacher import split_teacher_obs
from lwbc.sim.observations import HistoryBuffer
from lwbc.tasks.tracking import TaskCfg, TrackingTask
from lwbc.text.encoders import TextEncoder
from lwbc.train.buffer import ExperienceBuffer, FieldSpec
from lwbc.train.relative import RelativeTracker
from lwbc.train.states import latest_state, pack_history, state_path, unpack_history, write_state
from lwbc.train.student_cfg import (  # noqa: F401 (named here too)
    READABLE_TRAIN_STATE_VERSIONS,
    TRAIN_STATE_FORMAT,
    TRAIN_STATE_VERSION,
    StudentTrainCfg,
    cfg_to_json,
    make_student_train_cfg,
)

log = logging.getLogger(__name__)


def load_teacher(path: str | os.PathLike[str], action_scale_rad: float,
                 task: TaskCfg | None = None) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The teacher actor of a ``teacher`` checkpoint, checked to be a reference residual at
    ``action_scale_rad`` (or, when ``task`` gives per-joint scales, at those) whose robot and
    observation settings are the ``task``'s."""
    meta, state = read_checkpoint(path)
    if meta["kind"] != "teacher":
        raise LwbcError(f"{meta['source']}: is a {meta['kind']} checkpoint; --teacher needs a teacher "
                        "checkpoint (the teacher.pt written by `lwbc train teacher`)")
    check_contract(meta)
    param = str(meta.get("train_config", {}).get("action_parameterisation", ""))
    if not param.startswith("reference_joint_pos"):
        raise LwbcError(f"{meta['source']}: the teacher does not record a reference-residual action "
                        f"parameterisation (train_config['action_parameterisation'] = {param!r}); export "
                        "it with `lwbc train teacher`")
    scales = [float(x) for x in meta["contract"]["action_scale"]]
    wanted = list(task.action_scale_per_joint) if task is not None and task.action_scale_per_joint else \
        [action_scale_rad] * len(scales)
    if max(abs(a - b) for a, b in zip(scales, wanted)) > 1e-9:
        raise LwbcError(f"{meta['source']}: the teacher's action scale is {scales[0]} rad (first joint), the task "
                        f"uses {wanted[0]} rad")
    if task is not None:
        from lwbc.policies.checkpoint import contract_of
        from lwbc.tasks.tracking import task_overrides_for_contract

        for key, value in task_overrides_for_contract(contract_of(meta)).items():
            if key != "action_scale_per_joint" and getattr(task, key) != value:  # scales: checked above
                raise LwbcError(f"{meta['source']}: the teacher needs the task's {key} = {value!r}, "
                                f"this run has {getattr(task, key)!r}")
    return build_module(meta, state), meta


def file_digest(path: str | os.PathLike[str]) -> str:
    """Short sha256 of a file (identifies the teacher a run distils)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}


class StudentTrainer:
    """DAgger: the task, teacher, student, buffer and optimiser, with checkpoints (see module docstring)."""

    def __init__(self, cfg: StudentTrainCfg, clips: list, teacher_path: str | os.PathLike[str],
                 encoder: TextEncoder, out_dir: str | os.PathLike[str], motions_id: str) -> None:
        from lwbc.sim.batch import available_cores

        self.cfg, self.encoder, self.motions_id = cfg, encoder, motions_id
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(cfg.task.seed)
        torch.set_num_threads(cfg.torch_threads or available_cores())
        self.teacher_path = str(teacher_path)
        self.teacher, self.teacher_meta = load_teacher(teacher_path, cfg.task.action_scale_rad, cfg.task)
        self.teacher_digest = file_digest(self.teacher_meta["source"])
        self.student_cfg = make_student_cfg(cfg.arch, cfg.preset, text_dim=encoder.dim,
                                            text_normalization=cfg.text_normalization)
        self.student = make_student(self.student_cfg).train()
        use_fast_elu(self.teacher)
        use_fast_elu(self.student)
        self.contract = make_contract(leg_natural_freq_hz=cfg.task.leg_natural_freq_hz)
        self._offset = np.asarray(self.contract.action_offset_rad, np.float64)
        self._scale = np.asarray(self.contract.action_scale, np.float64)
        self.optimizer = torch.optim.Adam(self.student.parameters(), lr=cfg.learning_rate)
        self.rng = np.random.default_rng(cfg.task.seed + 104729)
        self.task = TrackingTask(cfg.task, clips)
        n = self.task.num_envs

        self.captions: list[str] = []
        self.clip_captions: list[np.ndarray] = []
        for clip in clips:
            texts = list(getattr(clip, "captions", ()) or ()) or [clip.name.replace("_", " ")]
            ids = []
            for text in texts:
                if text not in self.captions:
                    self.captions.append(text)
                ids.append(self.captions.index(text))
            self.clip_captions.append(np.array(ids, dtype=np.int64))
        self.text_table = encoder.encode(self.captions)
        self.world_caption = np.zeros(n, dtype=np.int64)
        self._draw_captions(np.arange(n))

        steps, obs_dim = self.student_cfg.history_steps, self.student_cfg.obs_dim
        self.history = HistoryBuffer(steps, obs_dim, self.contract.history_stride)
        self.history.push(self.task.sim.proprio_obs().astype(np.float32))
        self.history.reset()  # the first collected step fills each world's history with its o_t
        window = int(round(cfg.relative_window_s / self.task.dt_s))
        self.tracker = RelativeTracker(n, window, cfg.relative_every_step)
        self.tracker.reset(np.arange(n), self._root_diff_xy())
        self.buffer = ExperienceBuffer(cfg.buffer_capacity, {
            "history": FieldSpec((steps, obs_dim)), "proprio": FieldSpec((obs_dim,)),
            "caption": FieldSpec((), "int32"), "teacher_action": FieldSpec((self.student_cfg.num_actions,)),
        }, max_bytes=cfg.max_buffer_bytes)
        self.iteration = 0
        self.log_history: list[dict[str, float]] = []
        self._writer: Any = None

    # -- collection --------------------------------------------------------------------------
    def _draw_captions(self, world_ids: np.ndarray) -> None:
        for w in world_ids:
            options = self.clip_captions[self.task.clip[w]]
            self.world_caption[w] = options[self.rng.integers(len(options))]

    def _root_diff_xy(self) -> np.ndarray:
        ref_root = self.task.ref.frame(self.task.clip, self.task.time_s).root_pos_w
        return self.task.sim.base_pos_w[:, :2] - ref_root[:, :2]

    def beta(self) -> float:
        """Probability that the teacher acts in the current iteration."""
        if self.cfg.beta_start <= 0:
            return 0.0
        return self.cfg.beta_start * max(0.0, 1.0 - self.iteration / self.cfg.beta_iterations)

    def collect_step(self, beta: float = 0.0) -> dict[str, float]:
        """One control step: student acts, teacher labels, the pair is stored (steps 1-3)."""
        task, sim = self.task, self.task.sim
        if self.cfg.relative_tracking:
            task.ref_offset_w[:, :2] = self.tracker.update(self._root_diff_xy())
        proprio = sim.proprio_obs().astype(np.float32)
        self.history.push(proprio)
        text = self.text_table[self.world_caption]
        teacher_obs = torch.from_numpy(task.observation())
        with torch.inference_mode():
            raw_s = self.student(torch.from_numpy(self.history.array), torch.from_numpy(text),
                                 torch.from_numpy(proprio)).numpy()
            raw_t = self.teacher(**split_teacher_obs(teacher_obs, self.teacher.cfg.state_dim)).numpy()
        targets_t = task.targets_from_action(raw_t.astype(np.float64))
        targets_s = self._offset + self._scale * raw_s.astype(np.float64)
        self.buffer.add(history=self.history.array, proprio=proprio, caption=self.world_caption.astype(np.int32),
                        teacher_action=((targets_t - self._offset) / self._scale).astype(np.float32))
        self.student.update_normalization(torch.from_numpy(proprio), torch.from_numpy(text))
        applied = targets_s
        if beta > 0:
            applied = np.where((self.rng.random(task.num_envs) < beta)[:, None], targets_t, targets_s)
        result = task.step_targets(applied)
        done = np.flatnonzero(result.terminated | result.time_out)
        if len(done):
            self.history.reset(done)
            self._draw_captions(done)
            self.tracker.reset(done, self._root_diff_xy()[done])
        err = np.clip(targets_s, task.joint_lo, task.joint_hi) - targets_t
        return {"action_err_rad": float(np.sqrt(np.mean(err**2))),
                "keypoint_tracking": result.log["Reward/keypoint_tracking"],
                "keypoint_err_m": result.log["Task/mean_keypoint_err_m"],
                "terminated": float(np.mean(result.terminated))}

    # -- learning ----------------------------------------------------------------------------
    def loss_on_batch(self, batch: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(loss, squared action error, KL) of a buffer batch (step 4); KL is 0 for the MLP."""
        history = torch.from_numpy(batch["history"])
        text = torch.from_numpy(self.text_table[batch["caption"]])
        obs = torch.from_numpy(batch["proprio"])
        target = torch.from_numpy(batch["teacher_action"])
        if isinstance(self.student, CvaeStudent):
            pred, mu, logvar = self.student.forward_train(history, text, obs)
            kl = kl_divergence(mu, logvar).mean()
        else:
            pred, kl = self.student(history, text, obs), torch.zeros(())
        mse = (pred - target).square().sum(dim=-1).mean()
        return mse + self.cfg.lambda_kl * kl, mse, kl

    def update_on_batch(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One gradient step on a batch (step 5)."""
        loss, mse, kl = self.loss_on_batch(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.student.parameters(), self.cfg.max_grad_norm)
        self.optimizer.step()
        return {"loss": float(loss.detach()), "action_mse": float(mse.detach()), "kl": float(kl.detach())}

    def iterate(self) -> dict[str, float]:
        """One DAgger iteration: collect, then one epoch of updates; returns its log row."""
        t0, cpu0 = time.time(), time.process_time()
        beta = self.beta()
        steps = [self.collect_step(beta) for _ in range(self.cfg.steps_per_iteration)]
        t_collect = time.time() - t0
        if self.cfg.updates_per_iteration:
            updates = [self.update_on_batch(self.buffer.sample(self.cfg.batch_size, self.rng))
                       for _ in range(self.cfg.updates_per_iteration)]
        else:
            updates = [self.update_on_batch(b) for _ in range(self.cfg.epochs_per_iteration)
                       for b in self.buffer.epoch(self.cfg.batch_size, self.rng)]
        t_learn = time.time() - t0 - t_collect
        self.iteration += 1
        samples = self.cfg.steps_per_iteration * self.task.num_envs
        # every thread of this process (simulator pool included), summed over resumes
        cpu_total = float(self.log_history[-1].get("cpu_s_total", 0.0)) if self.log_history else 0.0
        row = {"iteration": float(self.iteration), "steps_per_s": samples / max(t_collect + t_learn, 1e-9),
               "collect_s": t_collect, "learn_s": t_learn, "cpu_s_total": cpu_total + time.process_time() - cpu0,
               "updates": float(len(updates)), "beta": beta,
               "buffer_rows": float(len(self.buffer)), "curriculum_level": float(self.task.level)}
        for key in ("loss", "action_mse", "kl"):
            row[key] = float(np.mean([u[key] for u in updates]))
        for key in steps[0]:
            row[key] = float(np.mean([s[key] for s in steps]))
        self.log_history.append(row)
        return row

    def train(self, iterations: int, progress: bool = True,
              cpu_budget_s: float | None = None) -> list[dict[str, float]]:
        """Run DAgger iterations up to ``iterations`` in total, saving every ``save_interval``;
        ``cpu_budget_s`` stops earlier, after the iteration at which the run has used that much
        CPU time in total (``cpu_s_total``, summed over resumes), and saves: A/B arms of equal CPU."""
        from torch.utils.tensorboard import SummaryWriter

        if self._writer is None:
            self._writer = SummaryWriter(log_dir=str(self.out_dir / "tb"))
        start, t_start = self.iteration, time.time()
        while self.iteration < iterations:
            row = self.iterate()
            for key, value in row.items():
                if key != "iteration":
                    self._writer.add_scalar(f"Student/{key}", value, self.iteration)
            if progress:
                eta_s = (time.time() - t_start) / (self.iteration - start) * (iterations - self.iteration)
                log.info(f"it {self.iteration:5d}/{iterations}  {row['steps_per_s']:6.0f} steps/s  "
                         f"loss {row['loss']:.4f}  kl {row['kl']:.3f}  act_err {row['action_err_rad']:.3f} rad  "
                         f"keypoint {row['keypoint_tracking']:.3f}  beta {row['beta']:.2f}  ETA {eta_s / 60:6.1f} min")
            over_budget = cpu_budget_s is not None and row["cpu_s_total"] >= cpu_budget_s
            if self.iteration % self.cfg.save_interval == 0 or self.iteration == iterations or over_budget:
                self.save()
            if over_budget:
                log.info(f"CPU budget of {cpu_budget_s / 60:.1f} min reached at iteration {self.iteration}")
                break
        self._writer.flush()
        return self.log_history

    # -- checkpoints -------------------------------------------------------------------------
    def checkpoint_path(self, iteration: int) -> Path:
        """Where the training state of an iteration is written."""
        return state_path(self.out_dir, iteration)

    def latest_checkpoint(self) -> Path | None:
        """The newest training state in ``out_dir``, if any."""
        return latest_state(self.out_dir)

    def save(self) -> Path:
        """Write the full training state (exact resume), update ``latest``, prune old states."""
        task_arrays, task_json = self.task.get_state()
        hist = self.history.get_state()
        runtime = {"history": hist["array"], "history_count": hist["count"],
                   "history_fresh": hist["fresh"], "world_caption": self.world_caption,
                   "tracker_ring": self.tracker.ring, "tracker_count": self.tracker.count,
                   "tracker_offset": self.tracker.offset_xy}
        state = {
            "format": TRAIN_STATE_FORMAT, "version": TRAIN_STATE_VERSION, "iteration": self.iteration,
            "student": self.student.state_dict(), "optimizer": self.optimizer.state_dict(),
            "torch_rng": torch.get_rng_state(), "task_arrays": _tensors(task_arrays), "task_json": task_json,
            "runtime": _tensors(runtime), "buffer": _tensors(self.buffer.state_dict()),
            "numpy_rng_json": json.dumps(self.rng.bit_generator.state),
            "config_json": json.dumps(cfg_to_json(self.cfg)), "encoder_json": json.dumps(self.encoder.describe()),
            "teacher_digest": self.teacher_digest, "motions": self.motions_id,
            "history_zjson": pack_history(self.log_history),
        }
        return write_state(self.checkpoint_path(self.iteration), state, self.cfg.keep_checkpoints)

    def load(self, path: str | os.PathLike[str]) -> None:
        """Restore a training state written by :meth:`save` (same options, encoder and teacher)."""
        path = Path(path)
        try:
            state = torch.load(path, weights_only=True)
        except Exception as error:
            raise LwbcError(f"{path}: not a readable student training state ({error})") from None
        if state.get("format") != TRAIN_STATE_FORMAT or state.get("version") not in READABLE_TRAIN_STATE_VERSIONS:
            raise LwbcError(f"{path}: training state {state.get('format')!r} version {state.get('version')!r}; "
                            f"this lwbc reads {TRAIN_STATE_FORMAT!r} versions "
                            f"{', '.join(map(str, READABLE_TRAIN_STATE_VERSIONS))}")
        saved_encoder = json.loads(state["encoder_json"])
        if saved_encoder != self.encoder.describe():
            raise LwbcError(f"{path}: the run was trained with text encoder {saved_encoder['id']!r} "
                            f"({saved_encoder['dim']}-d), not {self.encoder.id!r} ({self.encoder.dim}-d); "
                            f"resume with --encoder {saved_encoder['id'].split(':')[0]}")
        if state["teacher_digest"] != self.teacher_digest:
            raise LwbcError(f"{path}: the run distils another teacher checkpoint than {self.teacher_path}; "
                            "resume with the same --teacher file")
        from lwbc.train.teacher_cfg import upgrade_config

        saved = upgrade_config(json.loads(state["config_json"]), cfg_to_json(StudentTrainCfg()))
        if saved != cfg_to_json(self.cfg):
            raise LwbcError(f"{path}: was written with a different configuration; resume with the same options")
        missing = sorted(set(self.student.state_dict()) - set(state["student"]))
        if missing:
            raise LwbcError(f"{path}: the saved student lacks {', '.join(missing[:3])} (written by an lwbc whose "
                            "students did not standardise their text input); start a new run in another --out")
        self.student.load_state_dict(state["student"], strict=True)
        self.optimizer.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["torch_rng"])
        self.task.set_state({k: v.numpy() for k, v in state["task_arrays"].items()}, state["task_json"])
        rt = {k: v.numpy() for k, v in state["runtime"].items()}
        self.history.set_state({"array": rt["history"], "count": rt["history_count"], "fresh": rt["history_fresh"]})
        self.world_caption[:] = rt["world_caption"]
        self.tracker.ring[...], self.tracker.count[...] = rt["tracker_ring"], rt["tracker_count"]
        self.tracker.offset_xy[...] = rt["tracker_offset"]
        self.buffer.load_state_dict({k: v.numpy() for k, v in state["buffer"].items()})
        self.rng.bit_generator.state = json.loads(state["numpy_rng_json"])
        self.iteration = int(state["iteration"])
        self.log_history = unpack_history(state)

    def export_policy(self, path: str | os.PathLike[str]) -> Path:
        """Write the student as a self-describing ``cvae`` / ``mlp`` checkpoint (``load_policy`` reads it)."""
        train_config = {**cfg_to_json(self.cfg), "iteration": self.iteration, "motions": self.motions_id,
                        "teacher": self.teacher_path, "teacher_digest": self.teacher_digest,
                        "loss": "sum_j (a_T - a_S)^2 in raw action units + lambda_kl * KL (cvae)",
                        "final_loss": self.log_history[-1]["loss"] if self.log_history else None,
                        # the paper's "imitation loss": the behaviour-cloning term alone, comparable
                        # between CVAE and MLP students
                        "final_imitation_loss": (self.log_history[-1]["action_mse"]
                                                 if self.log_history else None)}
        meta = make_meta(self.cfg.arch, self.student_cfg.to_dict(), self.contract, text_encoder=self.encoder,
                         train_config=train_config)
        return save_checkpoint(path, self.student, meta)

    def close(self) -> None:
        """Release the simulator and the log writer."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.task.close()
