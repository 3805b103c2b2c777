"""Multi-process training through torchrun / PyTorch DDP.

    torchrun --nproc_per_node 4 -m cuvo train --config configs/stage1.yaml

torchrun sets `RANK`, `LOCAL_RANK`, `WORLD_SIZE`, `MASTER_ADDR`, `MASTER_PORT` for every process;
`init_distributed` reads them and joins the process group (NCCL on CUDA, gloo on CPU unless the config
names a backend). Without those variables everything runs as a single process (`DistInfo(rank=0,
world_size=1)`) and no process group is created.

Multi-node: run the same torchrun command on every node with `--nnodes N --node_rank i
--master_addr <node 0> --master_port <port>` (or `--rdzv_backend c10d --rdzv_endpoint <host:port>`); the
global batch `trainer.batch_size` is split evenly over all `WORLD_SIZE` processes.

What each rank does differently: its shard of every global batch (`cuvo.train.sampling`), its device
(`cuda:LOCAL_RANK`), and nothing else — augmentation draws are seeded per sample (by seed, epoch and dataset
index), so they do not depend on how the batch is split. Rank 0 alone logs, writes checkpoints and shows the
progress bar; the others wait at a barrier while it does.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from cuvo.errors import UserError


@dataclass(frozen=True)
class DistInfo:
    """Where this process sits in the job."""

    rank: int = 0
    """Global rank (0 = the one that logs and checkpoints)."""
    world_size: int = 1
    """Number of processes."""
    local_rank: int = 0
    """Rank on this node (selects the GPU)."""
    backend: str | None = None
    """The process-group backend, None when not distributed."""

    @property
    def distributed(self) -> bool:
        return self.world_size > 1 and self.backend is not None

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def env_dist_info() -> tuple[int, int, int]:
    """(rank, world_size, local_rank) from torchrun's environment; (0, 1, 0) outside torchrun."""
    try:
        rank = int(os.environ.get("RANK", "0"))
        world = int(os.environ.get("WORLD_SIZE", "1"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError as exc:
        raise UserError(f"bad torchrun environment (RANK/WORLD_SIZE/LOCAL_RANK): {exc}") from None
    return rank, world, local


def init_distributed(device: str = "auto", backend: str = "auto", timeout_s: float = 1800.0) -> DistInfo:
    """Join the process group when launched by torchrun (WORLD_SIZE > 1); else a single-process `DistInfo`.

    `backend`: "auto" (nccl when the device is CUDA, else gloo), "nccl" or "gloo".
    """
    rank, world, local = env_dist_info()
    if world <= 1:
        return DistInfo()
    if dist.is_initialized():
        return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local,
                        backend=dist.get_backend())
    use_cuda = device.startswith("cuda") or (device == "auto" and torch.cuda.is_available())
    if backend == "auto":
        backend = "nccl" if use_cuda else "gloo"
    if backend not in ("nccl", "gloo"):
        raise UserError(f"distributed.backend must be 'auto', 'nccl' or 'gloo', got {backend!r}")
    if use_cuda:
        torch.cuda.set_device(local)
    dist.init_process_group(backend=backend, timeout=datetime.timedelta(seconds=timeout_s))
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local, backend=backend)


def cleanup_distributed() -> None:
    """Leave the process group (safe to call when none exists)."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    if info.distributed:
        dist.barrier()


def all_reduce_sum(values: torch.Tensor, info: DistInfo) -> torch.Tensor:
    """Sum a tensor over all ranks (returns the input unchanged when not distributed)."""
    if info.distributed:
        values = values.clone()
        dist.all_reduce(values, op=dist.ReduceOp.SUM)
    return values


def any_rank(flag: bool, info: DistInfo, device: torch.device | str = "cpu") -> bool:
    """True when `flag` is true on at least one rank (so every rank takes the same branch)."""
    if not info.distributed:
        return bool(flag)
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    return bool(all_reduce_sum(t, info).item() > 0)


def wrap_ddp(model: torch.nn.Module, info: DistInfo, device: torch.device, find_unused: bool = False) -> torch.nn.Module:
    """`DistributedDataParallel(model)` when distributed, else `model`. Frozen parameters (SEA-RAFT in stage
    2) are left out of the gradient reduction automatically (they have requires_grad=False); `find_unused`
    for models whose trainable parameters are not all used in a step."""
    if not info.distributed:
        return model
    from torch.nn.parallel import DistributedDataParallel

    ids = [device.index] if device.type == "cuda" else None
    return DistributedDataParallel(model, device_ids=ids, output_device=ids[0] if ids else None,
                                   find_unused_parameters=find_unused)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside a DDP wrapper (or the model itself)."""
    return getattr(model, "module", model)


def rank_seed(seed: int, rank: int) -> int:
    """A per-rank seed for the global RNGs (dropout and other in-model randomness differ per rank)."""
    return (int(seed) * 1_000_003 + 7919 * int(rank)) % (2**63 - 1)


def device_for_rank(name: str, info: DistInfo) -> torch.device:
    """The torch device for `trainer.device` ("auto", "cpu", "cuda", "cuda:N"); torchrun ranks use
    cuda:LOCAL_RANK."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise UserError(f"trainer.device={name!r} but CUDA is not available on this machine (use cpu or auto)")
        if name == "cuda":
            return torch.device("cuda", info.local_rank if info.distributed else torch.cuda.current_device())
        return torch.device(name)
    if name != "cpu":
        raise UserError(f"trainer.device must be 'auto', 'cpu', 'cuda' or 'cuda:N', got {name!r}")
    return torch.device("cpu")
