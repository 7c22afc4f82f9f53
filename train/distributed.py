"""Data-parallel context: one process per device under `torchrun`, or a single process.

torchrun sets RANK / WORLD_SIZE / LOCAL_RANK; gloo runs on CPUs, nccl on GPUs. Only rank 0
writes files; every rank computes the same plan, so no state has to be broadcast.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistContext:
    """This process's place in a (possibly single-process) data-parallel run."""

    rank: int
    world: int
    device: torch.device

    @property
    def main(self) -> bool:
        """Rank 0: the process that writes the run directory."""
        return self.rank == 0

    def barrier(self) -> None:
        """Wait for every rank (a no-op in a single process)."""
        if self.world > 1:
            dist.barrier()


def pick_device(preference: str, local_rank: int) -> torch.device:
    """`auto` (this rank's GPU when there is one, else the CPU), `cuda` or any torch device."""
    if preference == "auto":
        return torch.device(f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu")
    if preference == "cuda":
        return torch.device(f"cuda:{local_rank}")
    return torch.device(preference)


def init_distributed(preference: str) -> DistContext:
    """Join the process group that torchrun's environment describes (nccl on GPUs, gloo on
    CPUs); without torchrun a single-process context."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(preference, local_rank)
    if world > 1 and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend)
    return DistContext(rank=rank, world=world, device=device)


def shutdown(context: DistContext) -> None:
    """Leave the process group `init_distributed` joined, if any."""
    if context.world > 1 and dist.is_initialized():
        dist.destroy_process_group()
