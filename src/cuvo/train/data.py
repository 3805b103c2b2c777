"""Training data: datasets from the config, the per-sample views (analogy augmentation), bad-sample handling.

`KeyedViews(base, views_fn, prepare_fn, seed)` is the Dataset the training DataLoader reads. Its keys are
`(epoch, index)` (from `cuvo.train.sampling.EpochBatchSampler`); for each key it

1. loads `base[index]` (a `PairSample`),
2. builds the views with a `torch.Generator` seeded by `sample_seed(seed, epoch, index)` — the original first,
   then the augmented versions (`views_fn(sample, generator) -> [PairSample]`; loss mode "random" keeps one
   of them, drawn with the same generator),
3. turns every view into network inputs + target (`prepare_fn(PairSample) -> {name: tensor}`, e.g.
   `cuvo.train.inputs.stage1_inputs`), all inside the DataLoader worker.

A sample that raises while loading or preparing (an unreadable or corrupt file, a non-finite flow or pose) is
not fatal: the item comes back as bad, with the error and a description of where it came from (the
dataset's `describe(index)` when it has one, else its `meta`). `collate_views` replaces bad samples by a
zero-weight copy of a good one (batch shapes stay fixed, which DDP needs) and hands the reports to the trainer,
which logs each one (`bad_samples.jsonl` in the run folder, a warning line) and stops with an error only when
the share of bad samples exceeds `data.max_bad_fraction`.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch.utils.data import Dataset

from cuvo.data.sample import PairSample
from cuvo.train.sampling import sample_seed


@dataclass
class Item:
    """One loaded training sample: its prepared views, or the reason it is bad."""

    key: tuple[int, int]
    """(epoch, dataset index)."""
    views: list[dict[str, torch.Tensor]] | None
    """Prepared views (index 0 = original unless loss mode "random"), None when bad."""
    error: str | None = None
    """Why the sample is bad."""
    where: str = ""
    """Which file / sequence / index the sample came from."""


@dataclass
class ViewBatch:
    """A collated training batch: one dict of batched tensors per view."""

    views: list[dict[str, torch.Tensor]]
    """Per view {name: (B, ...)}; empty when every sample of the batch was bad."""
    sample_weight: torch.Tensor
    """(B,) 1 for good samples, 0 for the stand-ins of bad ones."""
    keys: list[tuple[int, int]]
    """(epoch, index) of each sample."""
    bad: list[dict] = field(default_factory=list)
    """Reports {key, where, error} of the bad samples."""

    @property
    def size(self) -> int:
        return len(self.keys)

    @property
    def good(self) -> int:
        return int(self.sample_weight.sum().item()) if self.views else 0

    def to(self, device, non_blocking: bool = False) -> ViewBatch:
        views = [{k: (v.to(device, non_blocking=non_blocking)) for k, v in view.items()} for view in self.views]
        return ViewBatch(views, self.sample_weight.to(device), self.keys, self.bad)

    def pin_memory(self) -> ViewBatch:
        return ViewBatch([{k: v.pin_memory() for k, v in view.items()} for view in self.views],
                         self.sample_weight.pin_memory(), self.keys, self.bad)


def describe_sample(dataset, index: int, sample: PairSample | None = None) -> str:
    """A human-readable origin of a sample for error messages."""
    describe = getattr(dataset, "describe", None)
    if callable(describe):
        try:
            return str(describe(index))
        except Exception:  # describing must never fail the run
            pass
    if sample is not None and sample.meta:
        meta = {k: v for k, v in sample.meta.items() if k in ("dataset", "sequence", "indices", "path", "paths",
                                                                 "flow_path", "files")}
        if meta:
            return f"{type(dataset).__name__}[{index}] {meta}"
    return f"{type(dataset).__name__}[{index}]"


class KeyedViews(Dataset):
    """Dataset over `(epoch, index)` keys returning `Item`s (see the module docstring)."""

    def __init__(self, base: Dataset, views_fn: Callable | None, prepare_fn: Callable[[PairSample], dict],
                 seed: int = 0, pick_one: bool = False):
        self.base = base
        self.views_fn = views_fn
        self.prepare_fn = prepare_fn
        self.seed = int(seed)
        self.pick_one = pick_one

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, key) -> Item:
        if isinstance(key, (tuple, list)):
            epoch, index = int(key[0]), int(key[1])
        else:
            epoch, index = 0, int(key)
        sample = None
        try:
            sample = self.base[index]
            generator = torch.Generator()
            generator.manual_seed(sample_seed(self.seed, epoch, index))
            random_transform = getattr(self.base, "random_transform", None)
            if random_transform is not None:
                sample = random_transform(sample, generator)
            views = [sample] if self.views_fn is None else list(self.views_fn(sample, generator))
            if self.pick_one and len(views) > 1:
                views = [views[int(torch.randint(len(views), (1,), generator=generator))]]
            prepared = [self.prepare_fn(v) for v in views]
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            last = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
            origin = f" [{last.filename.rsplit('/', 1)[-1]}:{last.lineno}]" if last else ""
            return Item(key=(epoch, index), views=None, error=f"{type(exc).__name__}: {exc}{origin}",
                        where=describe_sample(self.base, index, sample))
        return Item(key=(epoch, index), views=prepared)


def collate_views(items: list[Item]) -> ViewBatch:
    """Stack `Item`s into a `ViewBatch`; bad items become zero-weight copies of the first good one."""
    keys = [it.key for it in items]
    bad = [{"key": list(it.key), "where": it.where, "error": it.error} for it in items if it.views is None]
    good = [it for it in items if it.views is not None]
    if not good:
        return ViewBatch(views=[], sample_weight=torch.zeros(len(items)), keys=keys, bad=bad)
    stand_in = good[0].views
    rows = [it.views if it.views is not None else stand_in for it in items]
    n_views = len(stand_in)
    views = []
    for v in range(n_views):
        names = list(stand_in[v])
        views.append({name: torch.stack([row[v][name] for row in rows]) for name in names})
    weight = torch.tensor([1.0 if it.views is not None else 0.0 for it in items])
    return ViewBatch(views=views, sample_weight=weight, keys=keys, bad=bad)


class Subset(Dataset):
    """The first `count` indices of a seeded shuffle of `base` (the paper's 27k / 90k / 270k subsets)."""

    def __init__(self, base: Dataset, count: int, seed: int = 0):
        n = len(base)
        if count > n:
            from cuvo.errors import UserError

            raise UserError(f"asked for {count} training pairs but the data has only {n}")
        generator = torch.Generator()
        generator.manual_seed(int(seed))
        self.base = base
        self.indices = torch.randperm(n, generator=generator)[:count].tolist() if count < n else list(range(n))

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, index: int) -> PairSample:
        return self.base[self.indices[index]]

    def describe(self, index: int) -> str:
        return describe_sample(self.base, self.indices[index])
