"""Inference-time tensors derived from parameters (a re-laid-out or folded weight), cached on the module.

A cache entry is keyed by the storage address and the version counter of every source tensor, so an
in-place update (an optimiser step, `load_state_dict`, `.to()`) makes the next call build it again
(inference tensors have no version counter: for them nothing is cached). Entries
live in the module's `__dict__`: they are not parameters or buffers and are not in the state dict.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import torch
from torch import nn

Derived = TypeVar("Derived")


def derived_tensor(owner: nn.Module, name: str, sources: tuple[torch.Tensor, ...],
                   build: Callable[[], Derived]) -> Derived:
    """`build()` (a function of `sources` only: a tensor or a tuple of them), cached on `owner` under `name` until a source changes.
    Built afresh on every call when a source is an inference tensor (one made under `torch.inference_mode`,
    e.g. a model constructed there): those keep no version counter, so a change could not be noticed."""
    if any(t.is_inference() for t in sources):
        with torch.no_grad():
            return build()
    key = tuple((t.data_ptr(), t._version, t.device, t.dtype, tuple(t.shape)) for t in sources)
    cache = owner.__dict__.setdefault("_derived_tensors", {})
    entry = cache.get(name)
    if entry is None or entry[0] != key:
        with torch.no_grad():
            entry = cache[name] = (key, build())
    return entry[1]
