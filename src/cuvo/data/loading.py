"""DataLoaders for training and evaluation: workers, pinned memory, per-(seed, epoch, rank, worker) seeds.

`derive_seed(seed, epoch, rank, worker)` mixes the four numbers with numpy's `SeedSequence`, so every
worker of every rank draws a different, reproducible stream in every epoch. `make_loader` builds one
epoch's `DataLoader`:

- the sampler order comes from `derive_seed(seed, epoch, rank=-1, worker=-1)` — the same on every rank —
  and a `DistributedSampler` splits it between ranks when `world_size > 1`;
- each worker seeds Python's `random`, numpy's global RNG and torch's RNG from
  `derive_seed(seed, epoch, rank, worker)` (with `num_workers=0` the main process does it for worker 0);
- batches are `PairSample`s stacked by `collate_pairs`, pinned when asked (and CUDA is there).

Call `make_loader` once per epoch (workers are cheap to start; persistent workers would keep the epoch
of their first seed). The decoded-image cache lives in `cuvo.data.images.DecodedCache` and is passed to
the datasets.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, RandomSampler, SequentialSampler

from cuvo.data.sample import TENSOR_FIELDS, PairSample, collate_pairs

SEED_SENTINEL = 2**31
"""Stands in for 'no rank' / 'no worker' (-1) inside the seed mix."""


def derive_seed(seed: int, epoch: int = 0, rank: int = 0, worker: int = 0) -> int:
    """A 63-bit seed from (base seed, epoch, rank, worker); different for every combination, reproducible."""
    words = [int(v) if v >= 0 else SEED_SENTINEL + (-int(v)) for v in (seed, epoch, rank, worker)]
    state = np.random.SeedSequence(words).generate_state(2, dtype=np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


def seed_everything(seed: int) -> None:
    """Seed Python's `random`, numpy's global RNG and torch's default generator."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


@dataclass
class PinnablePairs(PairSample):
    """A batched `PairSample` that DataLoader's pin-memory thread can pin (it calls `pin_memory()`)."""

    def pin_memory(self, device=None) -> "PinnablePairs":
        pinned = {name: getattr(self, name).pin_memory() for name in TENSOR_FIELDS if getattr(self, name) is not None}
        return self.replace(**pinned)


def _stack(values: list[torch.Tensor]) -> torch.Tensor:
    """torch.stack; inside a DataLoader worker straight into shared memory (as torch's default_collate does),
    which saves the copy the worker would otherwise make to send the batch to the main process."""
    if torch.utils.data.get_worker_info() is None:
        return torch.stack(values)
    first = values[0]
    storage = first._typed_storage()._new_shared(len(values) * first.numel(), device=first.device)
    out = first.new(storage).resize_(len(values), *first.shape)
    return torch.stack(values, out=out)


def collate_pinnable(samples: list[PairSample]) -> PinnablePairs:
    """`collate_pairs` (same checks and result), returning a `PinnablePairs` (still a `PairSample`); in DataLoader
    workers the tensors are stacked directly into shared memory."""
    return collate_pairs(samples, stack=_stack, sample_type=PinnablePairs)


@dataclass
class WorkerInit:
    """`worker_init_fn` that seeds each worker from (seed, epoch, rank, worker) (picklable)."""

    seed: int
    epoch: int
    rank: int

    def __call__(self, worker_id: int) -> None:
        seed_everything(derive_seed(self.seed, self.epoch, self.rank, worker_id))
        torch.set_num_threads(1)
        # (not cv2.setNumThreads: in a forked worker it can deadlock on the thread pool inherited from a
        # parent that already ran parallel OpenCV code)


def make_loader(dataset: Dataset, batch_size: int, *, shuffle: bool = True, seed: int = 0, epoch: int = 0,
                rank: int = 0, world_size: int = 1, num_workers: int = 2, pin_memory: bool | None = None,
                drop_last: bool = False, prefetch_factor: int | None = None, collate_fn=collate_pinnable) -> DataLoader:
    """One epoch's DataLoader over `dataset` (see the module docstring for the seeding).

    `pin_memory=None` pins when CUDA is available. With `world_size > 1` each rank sees its own shard
    of the same shuffled order (`DistributedSampler`, padded to equal length unless `drop_last`).
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    order_seed = derive_seed(seed, epoch, -1, -1)
    if world_size > 1:
        sampler = DistributedSampler(dataset, num_replicas=world_size, rank=rank, shuffle=shuffle,
                                     seed=order_seed % (2**31), drop_last=drop_last)
        sampler.set_epoch(0)  # the epoch is already in order_seed
    elif shuffle:
        generator = torch.Generator()
        generator.manual_seed(order_seed)
        sampler = RandomSampler(dataset, generator=generator)
    else:
        sampler = SequentialSampler(dataset)
    if pin_memory is None:
        pin_memory = torch.cuda.is_available()
    init = WorkerInit(seed, epoch, rank)
    if num_workers == 0:  # the main process draws as worker 0 would (its thread settings stay as they are)
        seed_everything(derive_seed(seed, epoch, rank, 0))
    kwargs = {}
    if num_workers > 0 and prefetch_factor is not None:
        kwargs["prefetch_factor"] = prefetch_factor
    return DataLoader(dataset, batch_size=batch_size, sampler=sampler, num_workers=num_workers,
                      collate_fn=collate_fn, pin_memory=pin_memory, drop_last=drop_last,
                      worker_init_fn=init if num_workers > 0 else None, persistent_workers=False, **kwargs)
