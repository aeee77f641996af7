"""A student playing live: one simulated world following whatever command it is given now.

``lwbc view --policy CKPT --text "..."`` shows this on a web page (:mod:`lwbc.analysis.viewer`
draws it; this module simulates it, so the analysis stage never steps a simulator). The command
can change at any control step: the new text is encoded once, the student reads the new
embedding from the next step on, and the ghost starts the new command's reference clip from
where the robot stands (:class:`~lwbc.eval.ghost.CommandGhost`). Unlike :func:`lwbc.eval.rollout.run_plan`
there is no plan and no end: the caller steps it as long as it is watched, at whatever rate real
time allows, and reads the robot and ghost poses between steps.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from lwbc.errors import LwbcError


class LiveStudent:
    """A student checkpoint in one free world, commanded by text that may change between steps.

    Thread-safe: a web server's callbacks may call :meth:`set_command` and :meth:`reset` while
    another thread calls :meth:`step`.
    """

    def __init__(self, policy: str, text: str, reference_clips: list | None = None) -> None:
        from lwbc.eval.provenance import encoder_for
        from lwbc.eval.rollout import _default_references, plan_sim_cfg
        from lwbc.policies.checkpoint import read_checkpoint, resolve_checkpoint
        from lwbc.policies.loading import load_policy
        from lwbc.sim.batch import BatchedSim

        self.path = resolve_checkpoint(policy)
        self.meta, _ = read_checkpoint(self.path)
        if self.meta["kind"] == "teacher":
            raise LwbcError(f"{self.path}: live play follows text; give a student (cvae or mlp), not a teacher")
        if not text.strip():
            raise LwbcError("--text must hold a command, e.g. --text 'walk forward'")
        self.encoder = encoder_for(self.meta)
        self.student = load_policy(self.path, encoder=self.encoder)
        self.sim = BatchedSim(plan_sim_cfg(self.student, randomize=False))
        self.clips = reference_clips if reference_clips is not None else _default_references()
        self.time_s = 0.0
        self._lock = threading.Lock()
        self._ghost_qpos: np.ndarray | None = None
        self.set_command(text)

    @property
    def model(self) -> Any:
        """The MuJoCo model the world simulates (to draw it)."""
        return self.sim.base_model

    @property
    def dt_s(self) -> float:
        """One control step (s)."""
        return float(self.sim.dt_s)

    def set_command(self, text: str) -> None:
        """Follow ``text`` from the next step on; the ghost starts that command's clip from here."""
        from lwbc.eval.command_fidelity import resolve_family
        from lwbc.eval.ghost import CommandGhost

        embedding = np.asarray(self.encoder.encode([text]), np.float32)
        ghost = CommandGhost([resolve_family(text, None, self.clips, self.encoder.encode)], self.clips)
        with self._lock:
            self.text, self._embedding, self._ghost = text, embedding, ghost
            self._command_start_s = self.time_s

    def reset(self) -> None:
        """Put the robot back at home and restart the current command."""
        with self._lock:
            self.sim.reset([0])
            self.student.reset(None)
        self.set_command(self.text)

    def step(self) -> None:
        """One control step of the student under the current command."""
        with self._lock:
            targets = self.student.act({"proprio": self.sim.proprio_obs(), "text_emb": self._embedding})
            self.sim.step(np.asarray(targets, np.float64))
            self.time_s += self.dt_s
            self._ghost_qpos = self._ghost.at(0, self.time_s - self._command_start_s, self.sim.qpos[0])[0]

    def robot_qpos(self) -> np.ndarray:
        """The robot's generalised position now."""
        with self._lock:
            return self.sim.qpos[0].copy()

    def ghost_qpos(self) -> np.ndarray | None:
        """The ghost's generalised position after the last step (None before the first)."""
        with self._lock:
            return None if self._ghost_qpos is None else self._ghost_qpos.copy()

    def status(self) -> dict[str, str]:
        """What the page shows beside the robot."""
        with self._lock:
            qpos, qvel = self.sim.qpos[0], self.sim.qvel[0]
            return {"t": f"{self.time_s:.2f} s", "command": self.text, "base height": f"{qpos[2]:.3f} m",
                    "pelvis speed": f"{np.linalg.norm(qvel[:2]):.2f} m/s"}

    def close(self) -> None:
        """Stop the simulator's worker threads."""
        self.sim.close()


__all__ = ["LiveStudent"]
