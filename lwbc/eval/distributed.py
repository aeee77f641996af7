"""Evaluation across a Ray cluster: ``lwbc eval SUITE --policy CKPT --ray [ADDRESS]``.

**Units.** A suite's work splits into units that share nothing: every unfinished (policy, batch)
of its clip or command episodes (simulator seed ``base_seed + batch index``, as in a local run)
and every (policy, experiment) still to run (seed ``base_seed + SEED_OFFSET[experiment]``). Each
unit is one call to an :class:`~lwbc.eval.ray_worker.EvalWorker` actor, which runs the code a local run runs
(:func:`lwbc.eval.runner.run_batch`, :func:`lwbc.eval.experiments.experiment_rows`) and sends back
the results together with the MCAP files and artifacts it wrote into a temporary folder, so the
machines need no shared filesystem.

**Results.** The driver appends each unit's rows to ``metrics.csv`` as the unit finishes (an
interrupted run keeps them, and ``--resume``, local or Ray, runs only the rest) and moves the
progress bar. When every unit is done it rewrites this session's rows in the order a local run
writes them (batches, then experiments, policy by policy), so ``metrics.csv`` and ``summary.json``
(whose bootstrap resamples rows in file order) are identical to a local run's.

**Workers.** One actor per CPU of the cluster (or ``--ray-workers``), each with one CPU and one
simulator thread (the simulator gives the same trajectories for any thread count). An actor takes
the motion library from the object store once and loads each checkpoint at most once, from bytes
sent once through the object store; the counts come back with every result and are reported.

**Failures.** A unit whose worker died (process killed, node lost, out of memory) is resubmitted
to a new worker, at most :data:`MAX_ATTEMPTS` times in all; every retry is printed and counted
(``retries`` in the report) and none is dropped: a unit that fails that often stops the run with
an error, finished units kept for ``--resume``. An lwbc error inside a unit (bad input) stops the
run at once.

**Cluster.** ``--ray`` alone starts a local cluster on the loopback interface for this run and
stops it afterwards; ``--ray auto`` joins the cluster started on this machine by ``ray start``;
``--ray HOST:PORT`` joins the cluster whose head listens there. Before any unit runs, every node
must import this lwbc (one error line names the node that cannot).
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from collections import deque
from pathlib import Path
from typing import Any

from lwbc.errors import LwbcError
from lwbc.eval.ray_worker import EvalWorker, policy_source
from lwbc.outputs import atomic_output

RAY_REQUIREMENT = "ray==2.61.0"
INSTALL_HINT = (f'--ray needs Ray, which is not installed: pip install -e ".[distributed]" '
                f'(or pip install "{RAY_REQUIREMENT}")')
MAX_ATTEMPTS = 3
"""Tries per unit (the first run and two retries) before a run with dying workers stops."""
PROBE_TIMEOUT_S = 120.0
"""How long the check that every node imports lwbc may take (a node's first worker starts)."""


def is_loopback(address: str | None) -> bool:
    """Whether ``address`` (None: a cluster started for this run) is on this machine's loopback interface."""
    if address is None:
        return True
    import ipaddress

    host = address.split("://", 1)[-1].rpartition(":")[0].strip("[]")
    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def import_ray(local: bool = False) -> Any:
    """The ``ray`` module, or one error line saying what to install.

    ``local``: the cluster is started here or listens on the loopback interface. Ray then has to
    stay on that interface: by default it replaces 127.0.0.1 by the machine's network address,
    where a loopback-only cluster does not answer (it reads the setting when it is imported)."""
    if local:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise LwbcError(INSTALL_HINT) from None
    return ray


def check_address(address: str) -> None:
    """Fail with one line unless a TCP server answers at ``HOST:PORT`` (or ``ray://HOST:PORT``).

    Ray itself keeps retrying an unreachable head for a minute before it gives up."""
    if address == "auto":
        return
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    if not sep or not host or not port.isdigit():
        raise LwbcError(f"--ray {address}: give HOST:PORT of the cluster's head, 'auto' (the cluster started "
                        "on this machine by `ray start`), or no address (a local cluster for this run)")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5.0).close()
    except OSError as err:
        raise LwbcError(f"--ray {address}: no Ray cluster answers there ({err.strerror or err}); start one "
                        "with `ray start --head` or give the head's HOST:PORT") from None


def _unit_label(unit: tuple[int, int | str], policies: list) -> str:
    policy, what = unit
    return f"{what} for {policies[policy].name}" if isinstance(what, str) else f"batch {what} of {policies[policy].name}"


class RayExecutor:
    """A connection to a Ray cluster that runs a suite's units (see the module docstring)."""

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        """Connect (``address`` None: start a local cluster) and check every node imports lwbc."""
        if workers is not None and workers < 1:
            raise LwbcError(f"--ray-workers must be at least 1, got {workers}")
        self.address = address or "local"
        self.requested_workers = workers
        self.retries: list[dict[str, Any]] = []
        self.workers: dict[tuple[str, int], dict[str, Any]] = {}
        local = address is None
        ray = import_ray(local=is_loopback(address))
        if not local:
            check_address(address)
        self._ray = ray
        try:
            if local:
                from lwbc.sim.batch import available_cores

                ray.init(num_cpus=available_cores(), include_dashboard=False, log_to_driver=False,
                         logging_level=logging.WARNING)
            else:
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise LwbcError(f"--ray {self.address}: cannot join the Ray cluster ({err})") from None
        try:
            self.nodes = self._check_nodes()
        except BaseException:
            self.close()
            raise

    def _check_nodes(self) -> int:
        """Every alive node imports this lwbc, at this version; returns the number of nodes."""
        import importlib
        import importlib.metadata

        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        import lwbc

        ray = self._ray
        nodes = [n for n in ray.nodes() if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0]
        if not nodes:
            raise LwbcError(f"--ray {self.address}: the cluster has no node with a CPU")
        # stdlib functions travel by reference, so the probe itself needs nothing but Python there
        probe = ray.remote(num_cpus=0, max_retries=0)(importlib.import_module)
        version = ray.remote(num_cpus=0, max_retries=0)(importlib.metadata.version)
        for node in nodes:
            where = NodeAffinitySchedulingStrategy(node["NodeID"], soft=False)
            refs = [probe.options(scheduling_strategy=where).remote("lwbc.eval.distributed"),
                    version.options(scheduling_strategy=where).remote("lwbc")]
            try:
                found = ray.get(refs, timeout=PROBE_TIMEOUT_S)[1]
            except ray.exceptions.GetTimeoutError:
                raise LwbcError(f"--ray {self.address}: node {node['NodeManagerAddress']} did not answer within "
                                f"{PROBE_TIMEOUT_S:.0f} s") from None
            except ray.exceptions.RayError as err:
                cause = getattr(err, "cause", None) or err
                raise LwbcError(f"--ray {self.address}: node {node['NodeManagerAddress']} cannot import lwbc "
                                f"({type(cause).__name__}: {str(cause).strip().splitlines()[-1]}); install this lwbc "
                                f"there (pip install -e \".[distributed]\" in a copy of this repository)") from None
            if found != lwbc.__version__:
                raise LwbcError(f"--ray {self.address}: node {node['NodeManagerAddress']} has lwbc {found}, this "
                                f"machine {lwbc.__version__}; install the same version on every node")
        return len(nodes)

    def close(self) -> None:
        """Disconnect; a local cluster started for this run is stopped."""
        self._ray.shutdown()

    def report(self) -> dict[str, Any]:
        """Cluster, workers (with their load counts) and every retry, for the printed result."""
        return {"address": self.address, "nodes": self.nodes, "workers": len(self.workers),
                "retries": len(self.retries), "retried_units": [r["unit"] for r in self.retries],
                "worker_loads": sorted(self.workers.values(), key=lambda w: (w["node"], w["pid"]))}

    def run_suite(self, suite: Any, clips: list, policies: list, out_dir: Path, pending: list, finished: set,
                  done: Any, command_table: tuple | None, bar: Any) -> None:
        """Run a suite's unfinished batches (``pending``: (policy index, batch index, episodes)) and its
        experiments still to run; rows into ``out_dir/metrics.csv`` as in a local run."""
        from lwbc.eval.experiments import experiment_csv, pending_experiments
        from lwbc.eval.results import CSV_COLUMNS, append_csv, episode_csv, file_stem

        csv_path = out_dir / "metrics.csv"
        have = set(zip(done["policy"], done["episode"], done["metric"]))
        episodes = {(p, index): batch for p, index, batch in pending}
        units: list[tuple[int, int | str]] = [(p, index) for p, index, _ in pending]
        units += pending_experiments(suite, clips, policies, out_dir, have, command_table)
        if not units:
            return
        kept = csv_path.read_bytes()  # the rows a resumed run keeps; this session's follow in local order
        texts: dict[tuple[int, int | str], str] = {}

        def finish(unit: tuple[int, int | str], result: dict[str, Any]) -> None:
            p, what = unit
            name = policies[p].name
            if isinstance(what, str):
                folder, text = out_dir / "artifacts" / file_stem(name), experiment_csv(
                    result["rows"], name, what, have, CSV_COLUMNS)
                bar.write(f"eval {suite.name}: {what} for {name}", file=sys.stderr)
            else:
                folder, parts = out_dir / "mcap" / file_stem(name), []
                for episode, steps, failure, values in result["episodes"]:
                    if (name, episode.episode_id) not in finished:
                        parts.append(episode_csv(name, episode, steps, failure, values))
                        finished.add((name, episode.episode_id))
                text = "".join(parts)
                bar.update(len(parts))
            for file_name, data in result["files"].items():
                with atomic_output(folder / file_name) as tmp:  # a Ctrl-C here leaves no half-written file
                    tmp.write_bytes(data)
            if text:
                append_csv(csv_path, text)
            texts[unit] = text

        ray = self._ray
        clips_ref = ray.put(clips)
        sources_ref = ray.put([policy_source(p) for p in policies])
        actor = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(EvalWorker)

        def call(worker: Any, unit: tuple[int, int | str]) -> Any:
            p, what = unit
            if isinstance(what, str):
                return worker.run_experiment.remote(p, what, command_table)
            return worker.run_batch.remote(p, episodes[unit], suite.episodes.base_seed + what, suite.recording.mcap)

        import torch

        count = self.requested_workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        torch_threads = torch.get_num_threads()
        self._dispatch(units, lambda: actor.remote(suite, [clips_ref], [sources_ref], 1, torch_threads), call, finish,
                       min(count, len(units)), policies, bar)
        tmp = csv_path.with_name(csv_path.name + ".tmp")
        tmp.write_bytes(kept + "".join(texts[u] for u in units).encode("utf-8"))
        os.replace(tmp, csv_path)

    def _dispatch(self, units: list, new_worker: Any, call: Any, finish: Any, count: int, policies: list,
                  bar: Any) -> None:
        """Keep ``count`` workers busy until every unit is finished; replace dead workers, retry their units."""
        ray = self._ray
        lost = (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.ObjectLostError, ray.exceptions.OutOfMemoryError, ray.exceptions.LocalRayletDiedError)
        queue, attempts = deque(units), {u: 0 for u in units}
        idle = [new_worker() for _ in range(count)]
        running: dict[Any, tuple[Any, tuple[int, int | str]]] = {}
        while queue or running:
            while queue and idle:
                worker, unit = idle.pop(), queue.popleft()
                attempts[unit] += 1
                running[call(worker, unit)] = (worker, unit)
            ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
            for ref in ready:
                worker, unit = running.pop(ref)
                try:
                    result = ray.get(ref)
                except lost as err:
                    label = _unit_label(unit, policies)
                    first = (str(err).strip().splitlines() or [""])[0][:200]
                    self.retries.append({"unit": label, "attempt": attempts[unit], "error": type(err).__name__})
                    if attempts[unit] >= MAX_ATTEMPTS:
                        raise LwbcError(f"ray: {label} failed {attempts[unit]} times, its worker lost each time "
                                        f"(last: {type(err).__name__}: {first}); finished units are kept in the "
                                        "result folder, rerun with --resume") from None
                    bar.write(f"ray: the worker running {label} was lost ({type(err).__name__}); retrying on a new "
                              f"worker (attempt {attempts[unit] + 1} of {MAX_ATTEMPTS})", file=sys.stderr)
                    ray.kill(worker, no_restart=True)
                    idle.append(new_worker())
                    queue.appendleft(unit)
                    continue
                except ray.exceptions.RayTaskError as err:
                    if isinstance(err.cause, LwbcError):
                        raise LwbcError(str(err.cause)) from None
                    raise err.as_instanceof_cause() from None
                stats = result["worker"]
                self.workers[(stats["node"], stats["pid"])] = stats
                idle.append(worker)
                finish(unit, result)


__all__ = ["RAY_REQUIREMENT", "INSTALL_HINT", "MAX_ATTEMPTS", "is_loopback", "import_ray", "check_address",
           "RayExecutor"]
