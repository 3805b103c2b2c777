"""Inference-time tensors derived from parameters (a re-laid-out or folded weight), cached on the module.

A cache entry is keyed by the storage address and the version counter of every source tensor, so an
in-place update (an optimiser step, `load_state_dict`, `.to()`) makes the next call build it again. Entries
live in the module's `__dict__`: they are not parameters or buffers and are not in the state dict.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn


def derived_tensor(owner: nn.Module, name: str, sources: tuple[torch.Tensor, ...],
                   build: Callable[[], torch.Tensor]) -> torch.Tensor:
    """`build()` (a function of `sources` only), cached on `owner` under `name` until a source changes."""
    key = tuple((t.data_ptr(), t._version, t.device, t.dtype, tuple(t.shape)) for t in sources)
    cache = owner.__dict__.setdefault("_derived_tensors", {})
    entry = cache.get(name)
    if entry is None or entry[0] != key:
        with torch.no_grad():
            entry = cache[name] = (key, build())
    return entry[1]
