"""Shared machinery of the `PairSample` transforms: batching, logging of the applied parameters."""

from __future__ import annotations

from dataclasses import fields

import torch

from cuvo.augment.params import Params, params_to_dict
from cuvo.data.sample import PairSample
from cuvo.errors import UserError

_TENSOR_FIELDS = tuple(f.name for f in fields(PairSample) if f.name != "meta")


def as_batch(sample: PairSample) -> tuple[PairSample, bool]:
    """A batched view of `sample` (leading B on every tensor) and whether the input was unbatched."""
    if not isinstance(sample, PairSample):
        raise UserError(f"analogy transforms take a PairSample, got {type(sample).__name__}")
    ref = sample.image0 if sample.image0 is not None else sample.flow
    if ref is None:
        raise UserError("sample holds neither images nor flow: nothing to augment")
    if ref.ndim == 3:
        changes = {name: getattr(sample, name).unsqueeze(0) for name in _TENSOR_FIELDS if getattr(sample, name) is not None}
        return sample.replace(**changes), True
    if ref.ndim != 4:
        raise UserError(f"images/flow must be (C,H,W) or (B,C,H,W), got shape {tuple(ref.shape)}")
    if sample.T_c0_c1.ndim != 3 or sample.intrinsics.ndim != 2:
        raise UserError("a batched sample needs T_c0_c1 (B,4,4) and intrinsics (B,4)")
    return sample, False


def unbatch(sample: PairSample, was_unbatched: bool) -> PairSample:
    if not was_unbatched:
        return sample
    changes = {name: getattr(sample, name)[0] for name in _TENSOR_FIELDS if getattr(sample, name) is not None}
    return sample.replace(**changes)


def log_params(meta, params: Params):
    """A new meta (dict, or list of dicts for a batch) with `params` appended to its ``"augment"`` list."""
    record = params_to_dict(params)
    if isinstance(meta, list):
        return [log_params(m, params) for m in meta]
    meta = dict(meta or {})
    meta["augment"] = list(meta.get("augment", [])) + [record]
    return meta


class AnalogyTransform:
    """A pose-aware transform: `sample_params(generator)` draws a parameter record, `apply(sample, params)`
    applies it deterministically (new sample; the input is never modified), `__call__` does both."""

    name = "transform"

    def sample_params(self, generator: torch.Generator | None = None) -> Params:  # pragma: no cover - abstract
        raise NotImplementedError

    def apply(self, sample: PairSample, params: Params) -> PairSample:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, sample: PairSample, generator: torch.Generator | None = None) -> PairSample:
        return self.apply(sample, self.sample_params(generator))

    def __repr__(self) -> str:
        options = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({options})"
