"""Multi-process PPO for the teacher over ``torch.distributed`` with the gloo backend (CPU ranks).

``torchrun --nproc-per-node N -m lwbc train teacher …`` starts N ranks on one machine;
``torchrun --nnodes M --nproc-per-node N --rdzv-backend c10d --rdzv-endpoint HOST:PORT -m lwbc
train teacher …`` (the same command on every machine) spreads them over M machines. torchrun sets
``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``LOCAL_WORLD_SIZE``, ``MASTER_ADDR`` and ``MASTER_PORT``;
:func:`setup` reads them and starts the gloo process group.

rsl-rl's runner wants ``cuda:<local_rank>`` devices and NCCL for several processes, but the
collectives its PPO uses are backend-agnostic: the gradient all-reduce after every backward pass
(``reduce_parameters``), the broadcast of rank 0's parameters (``broadcast_parameters``), the KL
all-reduce and learning-rate broadcast of the adaptive schedule, and the observation normaliser's
all-reduced statistics. :class:`GlooOnPolicyRunner` only sets the runner's multi-process fields
itself, for CPU ranks, so all of those run over gloo.

What each rank does (see :class:`lwbc.train.teacher.TeacherTrainer`): the same configuration,
its own worlds (``--envs`` per rank) with simulator and torch seed ``seed + rank``, and, unless a
thread count is given, an equal share of its machine's cores; parameters start from rank 0's and
stay identical because every rank applies the same averaged gradients (checked after every
update: :func:`check_in_sync`). Only rank 0 writes TensorBoard logs, checkpoints and the exported
policy, and prints progress; a checkpoint holds every rank's task state, gathered at save time.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TypeVar

import torch
import torch.distributed as dist
from rsl_rl.runners import OnPolicyRunner

from lwbc.errors import LwbcError

log = logging.getLogger(__name__)

T = TypeVar("T")
TORCHRUN_VARIABLES: tuple[str, ...] = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands in the job (one process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    local_world_size: int = 1
    """Ranks on this machine: they share its cores."""

    @property
    def is_distributed(self) -> bool:
        """More than one rank."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the one that writes logs and checkpoints."""
        return self.rank == 0


_CURRENT = DistInfo()


def setup() -> DistInfo:
    """This process's :class:`DistInfo` from torchrun's environment, the gloo group started on first call.

    Without ``WORLD_SIZE`` (or with 1) it is a plain single-process run and nothing is started."""
    global _CURRENT
    world = int(os.environ.get("WORLD_SIZE", "1") or 1)
    if world <= 1:
        _CURRENT = DistInfo()
        return _CURRENT
    missing = [k for k in TORCHRUN_VARIABLES if not os.environ.get(k)]
    if missing:
        raise LwbcError(f"WORLD_SIZE={world} but {', '.join(missing)} not set: start multi-process training with "
                        "torchrun (torchrun --nproc-per-node N -m lwbc train teacher ...)")
    rank, local_rank = int(os.environ["RANK"]), int(os.environ["LOCAL_RANK"])
    local_world = int(os.environ.get("LOCAL_WORLD_SIZE", str(world)))
    if not dist.is_initialized():
        dist.init_process_group(backend="gloo", rank=rank, world_size=world)
    elif dist.get_backend() != "gloo" or dist.get_world_size() != world:
        raise LwbcError(f"a {dist.get_backend()} process group of {dist.get_world_size()} ranks is already running; "
                        f"lwbc trains over gloo with WORLD_SIZE={world}")
    _CURRENT = DistInfo(rank, world, local_rank, local_world)
    return _CURRENT


def shutdown(info: DistInfo) -> None:
    """Wait for every rank, then end the process group (nothing for a single process)."""
    if info.is_distributed and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()


def rank_threads(threads: int, info: DistInfo) -> int:
    """Threads of one rank: ``threads``, or (0) the machine's cores shared among its ranks."""
    if threads:
        return threads
    from lwbc.sim.batch import available_cores

    return max(1, available_cores() // info.local_world_size)


def rank_task_cfg(task_cfg: Any, info: DistInfo) -> Any:
    """The task configuration of this rank: seed ``seed + rank`` and its share of the simulator threads.

    The run's configuration (saved in checkpoints, compared on resume) keeps the given seed."""
    if not info.is_distributed:
        return task_cfg
    return replace(task_cfg, seed=task_cfg.seed + info.rank, threads=rank_threads(task_cfg.threads, info))


class GlooOnPolicyRunner(OnPolicyRunner):
    """rsl-rl's ``OnPolicyRunner`` with its multi-process fields set for CPU ranks over gloo.

    rsl-rl's own setup checks for ``cuda:<local_rank>`` and starts NCCL; here :func:`setup` has
    already started gloo, and the algorithm gets the same ``multi_gpu`` configuration dict, so its
    gradient all-reduce and parameter broadcast run unchanged."""

    def _configure_multi_gpu(self) -> None:
        info = _CURRENT
        self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank = info.world_size, info.rank, info.local_rank
        self.is_distributed = info.is_distributed
        self.cfg["multi_gpu"] = ({"global_rank": info.rank, "local_rank": info.local_rank,
                                  "world_size": info.world_size} if info.is_distributed else None)


def make_runner(env: Any, train_cfg: dict, log_dir: str, info: DistInfo) -> OnPolicyRunner:
    """rsl-rl's runner on CPU; the gloo one when there are several ranks."""
    cls = GlooOnPolicyRunner if info.is_distributed else OnPolicyRunner
    return cls(env, train_cfg, log_dir=log_dir, device="cpu")


def digest(tensors: list[torch.Tensor]) -> str:
    """The first 16 hex digits of the SHA-256 of the tensors' bytes: equal exactly when bit-identical."""
    h = hashlib.sha256()
    for t in tensors:
        h.update(t.detach().contiguous().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def parameters_digest(alg: Any) -> str:
    """Digest of everything the actor and critic hold (weights, action noise, normaliser statistics)."""
    return digest([*alg.actor.state_dict().values(), *alg.critic.state_dict().values()])


def check_in_sync(alg: Any, rollout: str, info: DistInfo) -> dict[str, list[str]]:
    """Every rank's parameter and rollout digests (on every rank); an error when parameters differ.

    ``rollout`` is this rank's digest of the data it collected: it differs between ranks, which
    shows each rank stepped its own worlds."""
    mine = (parameters_digest(alg), rollout)
    every: list[Any] = [mine]
    if info.is_distributed:
        every = [None] * info.world_size
        dist.all_gather_object(every, mine)
    params, rollouts = [p for p, _ in every], [r for _, r in every]
    if len(set(params)) > 1:
        raise LwbcError(f"PPO ranks out of sync after an update: parameter digests {params}; every rank must run the "
                        "same lwbc, torch and configuration")
    return {"param_digests": params, "rollout_digests": rollouts}


def sum_over_ranks(value: float, info: DistInfo) -> float:
    """``value`` summed over every rank (itself for one process)."""
    if not info.is_distributed:
        return value
    t = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item())


def gather_to_main(obj: T, info: DistInfo) -> list[T] | None:
    """Every rank's ``obj`` in rank order on rank 0 (None elsewhere); ``[obj]`` for one process."""
    if not info.is_distributed:
        return [obj]
    out: list[Any] | None = [None] * info.world_size if info.is_main else None
    dist.gather_object(obj, out, dst=0)
    return out


def rank_state(state: dict, info: DistInfo) -> dict | None:
    """This rank's part of a training state: rank 0's at the top level, rank r's in ``ranks[r - 1]``.

    None for a rank the saved run did not have (it keeps its fresh worlds and its seed's random
    streams); rank 0 says once what a change of the number of ranks means."""
    saved = [state, *state.get("ranks", [])]
    n_saved, n_now = len(saved), info.world_size
    if info.is_main and n_now != n_saved:
        what = (f"ranks {n_saved}-{n_now - 1} start fresh worlds" if n_now > n_saved
                else f"the worlds of saved ranks {n_now}-{n_saved - 1} are dropped")
        log.info(f"resuming a {n_saved}-process training state on {n_now}: {what}")
    return saved[info.rank] if info.rank < n_saved else None


def on_main(fn: Callable[[], T], info: DistInfo) -> T:
    """``fn()`` computed on rank 0 and handed to every rank (an lwbc error there is raised on all).

    Only rank 0 reads the run folder, so ranks on machines without that folder resume as well."""
    if not info.is_distributed:
        return fn()
    box: list[Any] = [None]
    if info.is_main:
        try:
            box[0] = ("ok", fn())
        except Exception as error:  # the other ranks wait for this broadcast: tell them, then raise here
            box[0] = ("error" if isinstance(error, LwbcError) else "crash", str(error))
            dist.broadcast_object_list(box, src=0)
            raise
    dist.broadcast_object_list(box, src=0)
    status, value = box[0]
    if status == "error":
        raise LwbcError(value)
    if status == "crash":
        raise RuntimeError(f"rank 0 failed: {value}")
    return value


__all__ = ["TORCHRUN_VARIABLES", "DistInfo", "setup", "shutdown", "rank_threads", "rank_task_cfg",
           "GlooOnPolicyRunner", "make_runner", "digest", "parameters_digest", "check_in_sync", "sum_over_ranks",
           "gather_to_main", "rank_state", "on_main"]
