"""The Ray actor of a distributed evaluation (:mod:`lwbc.eval.distributed`).

An :class:`EvalWorker` runs units of one suite on a cluster node with the code a local run
runs (:func:`lwbc.eval.runner.run_batch`, :func:`lwbc.eval.experiments.experiment_rows`) and
sends back the results together with the files it wrote into a temporary folder, so the
machines need no shared filesystem. It takes the motion library from the object store once and
loads each checkpoint at most once, from the bytes the driver packed with
:func:`policy_source`; where the driver's file is missing on its node (or holds other bytes),
it writes a copy of those bytes first.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any


def policy_source(policy: Any) -> dict[str, Any]:
    """What a worker needs to load ``policy`` as the driver did: its file's bytes (not its path)."""
    out = {"name": policy.name, "source": policy.source, "sha256": policy.sha256,
           "robot_mjcf": policy.robot_mjcf, "file": None, "robot": None}
    if policy.sha256 is not None:
        out["file"] = Path(policy.source).read_bytes()
    if policy.robot_mjcf:
        out["robot"] = Path(policy.robot_mjcf).read_bytes()
    return out


def _local_copy(path: str, data: bytes, folder: Path) -> str:
    """``path`` when it holds ``data`` on this machine, else a copy of ``data`` under ``folder``."""
    import hashlib

    from lwbc.eval.provenance import file_sha256

    file = Path(path)
    if file.is_file() and file_sha256(file) == hashlib.sha256(data).hexdigest():
        return path
    copy = folder / hashlib.sha256(data).hexdigest()[:16] / file.name  # keeps the name: .onnx, stem
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_bytes(data)
    return str(copy)


class EvalWorker:
    """A Ray actor that runs units of one suite; motion library and checkpoints loaded once each."""

    def __init__(self, suite: Any, clips_ref: list, sources_ref: list, threads: int = 1, torch_threads: int = 1) -> None:
        import torch

        # torch's kernels round differently for other thread counts, so the workers use the driver's
        # count (the simulator's results do not depend on its own thread count)
        torch.set_num_threads(torch_threads)
        # the references come wrapped in lists so that Ray hands them over unresolved: the actor
        # fetches each object once, on first use, and counts it
        self.suite, self.threads = suite, threads
        self._clips_ref, self._sources_ref = clips_ref[0], sources_ref[0]
        self._clips: list | None = None
        self._sources: list[dict[str, Any]] | None = None
        self._policies: dict[int, Any] = {}
        self._copies: Path | None = None
        """Where checkpoints absent from this machine are written (made on first need)."""
        self.units = 0
        self.motion_library_loads = 0
        self.checkpoint_loads: dict[str, int] = {}

    def _clip_list(self) -> list:
        if self._clips is None:
            import ray

            self._clips = ray.get(self._clips_ref)
            self.motion_library_loads += 1
        return self._clips

    def _copy_dir(self) -> Path:
        if self._copies is None:
            self._copies = Path(tempfile.mkdtemp(prefix="lwbc-ray-"))
        return self._copies

    def _policy(self, index: int) -> Any:
        if index not in self._policies:
            import ray

            from lwbc.eval.policies import load_eval_policy

            if self._sources is None:
                self._sources = ray.get(self._sources_ref)
            src = self._sources[index]
            spec = src["source"] if src["file"] is None else _local_copy(src["source"], src["file"], self._copy_dir())
            policy = load_eval_policy(spec)
            policy.name, policy.source, policy.sha256 = src["name"], src["source"], src["sha256"]
            if src["robot"] is not None:
                policy.robot_mjcf = _local_copy(src["robot_mjcf"], src["robot"], self._copy_dir())
            self._policies[index] = policy
            self.checkpoint_loads[src["name"]] = self.checkpoint_loads.get(src["name"], 0) + 1
        return self._policies[index]

    def stats(self) -> dict[str, Any]:
        """This worker: process, node, units run, and how often it loaded the library and each checkpoint."""
        import ray

        return {"pid": os.getpid(), "node": ray.util.get_node_ip_address(), "units": self.units,
                "motion_library_loads": self.motion_library_loads, "checkpoint_loads": dict(self.checkpoint_loads)}

    def run_batch(self, policy_index: int, batch: list, seed: int, record: bool) -> dict[str, Any]:
        """One (policy, batch) unit: every episode's ``(episode, steps, failure, metrics)`` in the order
        they ended, and the MCAP files recorded (name -> bytes) when ``record``."""
        from contextlib import closing

        from lwbc.eval.runner import run_batch

        policy, clips = self._policy(policy_index), self._clip_list()
        with tempfile.TemporaryDirectory(prefix="lwbc-ray-") as tmp:
            mcap_dir = Path(tmp) if record else None
            with closing(run_batch(self.suite, clips, policy, batch, seed, self.threads, mcap_dir)) as ended:
                episodes = list(ended)
            files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
        self.units += 1
        return {"episodes": episodes, "files": files, "worker": self.stats()}

    def run_experiment(self, policy_index: int, experiment: str, commands: tuple | None) -> dict[str, Any]:
        """One (policy, experiment) unit: its rows and the artifacts it wrote (name -> bytes)."""
        from lwbc.eval.experiments import experiment_rows

        policy, clips = self._policy(policy_index), self._clip_list()
        with tempfile.TemporaryDirectory(prefix="lwbc-ray-") as tmp:
            rows = experiment_rows(self.suite, experiment, clips, policy, Path(tmp), self.threads, commands)
            files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
        self.units += 1
        return {"rows": rows, "files": files, "worker": self.stats()}


__all__ = ["EvalWorker", "policy_source"]
