"""Inference-time tensors derived from parameters (a re-laid-out or folded weight), cached on the module.

A cache entry is keyed by the identity, the storage address and the version counter of every source
tensor, so an in-place update (an optimiser step, `load_state_dict`, `.to()`) makes the next call build it
again. Inference tensors (made under `torch.inference_mode`) keep no version counter, so for them nothing is
cached, with one exception: a source that is itself a derived tensor (the Winograd transform of a folded
weight) is never changed in place, so its identity is key enough. The entry holds its sources, so such a
source cannot be freed and its address reused while the entry lives. Entries live in the module's
`__dict__`: they are not parameters or buffers and are not in the state dict.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import TypeVar

import torch
from torch import nn

Derived = TypeVar("Derived")

_DERIVED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
"""id -> tensor, for every tensor `derived_tensor` has built and cached (never modified in place). Keyed by
id: a `WeakSet` would compare tensors with `==`."""


def tracing() -> bool:
    """True while TorchScript tracing, torch.export or torch.compile records a model: exported graphs hold
    standard operators only (ONNX has no oneDNN fused kernels) and no tensors cached between calls."""
    return torch.jit.is_tracing() or torch.compiler.is_compiling()


def _is_derived(tensor: torch.Tensor) -> bool:
    return _DERIVED.get(id(tensor)) is tensor


def derived_tensor(owner: nn.Module, name: str, sources: tuple[torch.Tensor, ...],
                   build: Callable[[], Derived]) -> Derived:
    """`build()` (a function of `sources` only: a tensor or a tuple of them), cached on `owner` under `name`
    until a source changes. Built afresh on every call when a source is an inference tensor that is not
    itself a derived tensor (e.g. a parameter of a model constructed under `torch.inference_mode`): those
    keep no version counter, so a change could not be noticed."""
    # a traced graph must compute the tensor from its sources (and fake tensors have no storage address)
    if tracing() or any(t.is_inference() and not _is_derived(t) for t in sources):
        with torch.no_grad():
            return build()
    key = tuple((t.data_ptr(), None if t.is_inference() else t._version, t.device, t.dtype, tuple(t.shape))
                for t in sources)
    cache = owner.__dict__.setdefault("_derived_tensors", {})
    entry = cache.get(name)
    if entry is None or entry[1] != key or any(old is not new for old, new in zip(entry[0], sources)):
        with torch.no_grad():
            built = build()
        for tensor in built if isinstance(built, tuple) else (built,):
            _DERIVED[id(tensor)] = tensor
        entry = cache[name] = (sources, key, built)
    return entry[2]
