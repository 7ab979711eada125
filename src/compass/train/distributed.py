"""One specialist across processes: data-parallel residual PPO over ``torch.distributed``.

Each rank steps its own batch of ``num_envs`` envs (its own seed), rsl_rl's PPO averages
the gradients of every mini-batch across ranks (``multi_gpu_cfg``: all-reduce, adaptive
learning rate broadcast from rank 0), and rank 0 writes checkpoints, TensorBoard and the
progress bar. K ranks therefore train on K x ``num_envs`` envs per iteration, like Isaac
Lab's multi-GPU rsl_rl runs and DD-PPO. The backend is gloo on CPUs and NCCL on GPUs; this
project trains on CPUs.

Two ways in:

- ``compass train rl --nproc K`` spawns K local ranks (:func:`launch`), each with
  ``CPUs / K`` threads;
- ``torchrun --nnodes N --nproc-per-node K -m compass.cli train rl ...`` (one process per
  rank, ``RANK`` / ``WORLD_SIZE`` / ``MASTER_ADDR`` in the environment): ``train rl`` joins
  the process group from the environment (:func:`from_environment`).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist

from compass import threads as pools

RANK_SEED_STRIDE = 10_007
"""Rank r's envs and sampling noise are seeded with ``seed + r * RANK_SEED_STRIDE``."""


@dataclass(frozen=True)
class Rank:
    """A process's place in a data-parallel run (``world_size`` 1: a plain run)."""

    rank: int = 0
    world_size: int = 1

    @property
    def main(self) -> bool:
        """Whether this rank writes files (rank 0)."""
        return self.rank == 0

    def seed(self, seed: int) -> int:
        """The seed of this rank's envs and its sampling noise (rank 0 keeps ``seed``)."""
        return seed + self.rank * RANK_SEED_STRIDE

    def multi_gpu_cfg(self) -> dict[str, int] | None:
        """rsl_rl PPO's ``multi_gpu_cfg`` (None for one rank)."""
        if self.world_size == 1:
            return None
        return {"global_rank": self.rank, "local_rank": self.rank, "world_size": self.world_size}


def from_environment() -> Rank | None:
    """The rank torchrun gave this process, with its process group joined; None if not launched so."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size <= 1:
        return None
    if not dist.is_initialized():
        dist.init_process_group("gloo", init_method="env://")
    return Rank(dist.get_rank(), dist.get_world_size())


def _rank_main(
    rank: int, world_size: int, init_file: str, threads: int, base_dir: Path, out_dir: Path, cfg: Any
) -> None:
    from compass.train.residual_rl import train_residual

    pools.configure(threads)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world_size)
    try:
        train_residual(base_dir, out_dir, cfg, rank=Rank(rank, world_size))
    finally:
        dist.destroy_process_group()


def launch(base_dir: str | Path, out_dir: str | Path, cfg: object, nproc: int) -> Path:
    """Train one specialist on ``nproc`` local ranks (spawned processes); returns the run folder."""
    import torch.multiprocessing as mp

    if nproc < 1:
        raise ValueError(f"--nproc must be >= 1, got {nproc}")
    threads = pools.share(nproc)
    with tempfile.TemporaryDirectory() as tmp:
        init_file = str(Path(tmp) / "rendezvous")
        mp.start_processes(
            _rank_main,
            args=(nproc, init_file, threads, Path(base_dir), Path(out_dir), cfg),
            nprocs=nproc,
            start_method="spawn",
        )
    return Path(out_dir)


def all_mean(value: float, rank: Rank) -> float:
    """``value`` averaged over ranks (itself for one rank)."""
    if rank.world_size == 1:
        return value
    t = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t.item()) / rank.world_size


def check_in_sync(model: torch.nn.Module, rank: Rank) -> None:
    """Raise if the ranks' weights differ (the gradient all-reduce keeps them equal)."""
    if rank.world_size == 1:
        return
    total = torch.tensor([sum(float(p.double().sum()) for p in model.parameters())], dtype=torch.float64)
    high, low = total.clone(), total.clone()
    dist.all_reduce(high, op=dist.ReduceOp.MAX)
    dist.all_reduce(low, op=dist.ReduceOp.MIN)
    if float(high - low) > 1e-6 * max(1.0, abs(float(total))):
        raise RuntimeError(f"rank {rank.rank}: weights differ across ranks ({float(low)} vs {float(high)})")
