"""Resumable, rank-sharded batch sampling with per-sample seeds.

`EpochBatchSampler` cuts one epoch's shuffled order (a permutation seeded by `derive_seed(seed, epoch)`, the
same on every rank) into global batches of `global_batch` indices and gives each rank its contiguous share
(`global_batch / world_size` indices) of every global batch. It yields *keys* `(epoch, index)` instead of bare
indices, so a `KeyedDataset` can seed each sample's augmentation draw from `(seed, epoch, index)`: the draw is
then the same whichever rank or worker loads the sample, and whether the epoch runs from its start or resumes
in the middle (`start_batch`). Together with the checkpointed model/optimizer/scheduler state this is what
makes `--resume` exact and 2-process DDP equal to 1 process with the same global batch.
"""

from __future__ import annotations

import torch
from torch.utils.data import Sampler

from cuvo.data.loading import derive_seed
from cuvo.errors import UserError


def epoch_order(length: int, seed: int, epoch: int, shuffle: bool = True) -> torch.Tensor:
    """(length,) int64 dataset indices of one epoch: a permutation seeded by (seed, epoch), or 0..length-1."""
    if not shuffle:
        return torch.arange(length)
    generator = torch.Generator()
    generator.manual_seed(derive_seed(seed, epoch, -1, -1))
    return torch.randperm(length, generator=generator)


def sample_seed(seed: int, epoch: int, index: int) -> int:
    """The seed of one sample's random draws (augmentation) in one epoch."""
    return derive_seed(seed, epoch, -2, int(index))


class EpochBatchSampler(Sampler):
    """Batches of `(epoch, index)` keys for one rank; call `set_epoch(epoch, start_batch)` before iterating."""

    def __init__(self, length: int, global_batch: int, seed: int = 0, shuffle: bool = True, drop_last: bool = True,
                 rank: int = 0, world_size: int = 1):
        if length < 1:
            raise UserError("the training set is empty")
        if global_batch < 1:
            raise UserError(f"batch size must be >= 1, got {global_batch}")
        if global_batch % world_size:
            raise UserError(f"the global batch size {global_batch} must be divisible by the number of processes "
                            f"{world_size}")
        if drop_last and length < global_batch:
            raise UserError(f"the training set has {length} pairs, fewer than one batch of {global_batch}")
        self.length = int(length)
        self.global_batch = int(global_batch)
        self.local_batch = self.global_batch // world_size
        self.seed = int(seed)
        self.shuffle = shuffle
        self.drop_last = drop_last
        self.rank = rank
        self.world_size = world_size
        self.epoch = 0
        self.start_batch = 0

    @property
    def batches_per_epoch(self) -> int:
        full, rest = divmod(self.length, self.global_batch)
        return full if self.drop_last or rest == 0 else full + 1

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        self.epoch = int(epoch)
        self.start_batch = int(start_batch)

    def global_batch_indices(self, epoch: int, batch: int) -> torch.Tensor:
        """The dataset indices of global batch `batch` of `epoch` (all ranks together)."""
        order = epoch_order(self.length, self.seed, epoch, self.shuffle)
        return order[batch * self.global_batch:(batch + 1) * self.global_batch]

    def __len__(self) -> int:
        return max(0, self.batches_per_epoch - self.start_batch)

    def __iter__(self):
        order = epoch_order(self.length, self.seed, self.epoch, self.shuffle)
        for b in range(self.start_batch, self.batches_per_epoch):
            chunk = order[b * self.global_batch:(b + 1) * self.global_batch]
            if len(chunk) < self.global_batch:  # last, short batch (drop_last=False): split as evenly as possible
                per = -(-len(chunk) // self.world_size)
                mine = chunk[self.rank * per:(self.rank + 1) * per]
            else:
                mine = chunk[self.rank * self.local_batch:(self.rank + 1) * self.local_batch]
            yield [(self.epoch, int(i)) for i in mine]
