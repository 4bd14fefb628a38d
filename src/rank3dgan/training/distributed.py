"""Data-parallel training under ``torchrun`` (docs/training.md).

Every process holds the full G, D and E (same seed, same initial weights), draws its own share
of each batch, and gradients are averaged across processes before every optimizer step, which
is what DistributedDataParallel does. It is done by hand because a WGAN-GP critic step runs the
critic several times and differentiates through its input gradient (double backward), which
DDP's bucketed reducer does not support.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn

from rank3dgan.training.config import TrainingError


@dataclass(frozen=True)
class Process:
    """This process's place in the run."""

    rank: int
    """Global rank (0 writes files and logs)."""
    world_size: int
    """Number of processes."""
    device: torch.device
    """Training device of this process."""

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup(device: str) -> Process:
    """Pick the device and, under torchrun (WORLD_SIZE > 1), join the process group
    (NCCL on CUDA, gloo on CPU).

    Raises:
        TrainingError: an unknown device or CUDA requested but unavailable.
    """
    kind = torch.device(device).type
    if kind not in ("cpu", "cuda"):
        raise TrainingError(f"--device must be cpu or cuda, got {device!r}")
    if kind == "cuda" and not torch.cuda.is_available():
        raise TrainingError("--device cuda, but CUDA is not available here; use --device cpu")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return Process(0, 1, torch.device(device))
    rank = int(os.environ["RANK"])
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if kind == "cuda":
        torch.cuda.set_device(local)
        target = torch.device("cuda", local)
    else:
        target = torch.device("cpu")
    if not dist.is_initialized():
        dist.init_process_group("nccl" if kind == "cuda" else "gloo")
    return Process(rank, world, target)


def average_gradients(module: nn.Module, process: Process) -> None:
    """All-reduce and average the gradients of ``module`` over the processes."""
    if process.world_size == 1:
        return
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= process.world_size
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def gather_objects(obj: Any, process: Process) -> list[Any]:
    """Every process's ``obj``, in rank order (a one-element list without torchrun)."""
    if process.world_size == 1:
        return [obj]
    out: list[Any] = [None] * process.world_size
    dist.all_gather_object(out, obj)
    return out


def replica_spread(module: nn.Module, process: Process) -> float:
    """Largest difference of any parameter between processes (0.0 when they are in sync, as
    averaged gradients and equal seeds should keep them; always 0.0 for one process)."""
    if process.world_size == 1:
        return 0.0
    with torch.no_grad():
        flat = torch.cat([p.detach().reshape(-1).float() for p in module.parameters()])
        high, low = flat.clone(), flat.clone()
        dist.all_reduce(high, op=dist.ReduceOp.MAX)
        dist.all_reduce(low, op=dist.ReduceOp.MIN)
        return float((high - low).max())


def barrier(process: Process) -> None:
    if process.world_size > 1:
        dist.barrier()


def teardown(process: Process) -> None:
    if process.world_size > 1 and dist.is_initialized():
        dist.destroy_process_group()
