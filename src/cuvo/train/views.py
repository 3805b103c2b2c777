"""Running the original and augmented views of a batch through one shared network.

`forward_views(fn, views)` concatenates the views along the batch dimension, runs `fn` once (or in chunks of
at most `max_batch` samples, to bound memory) and splits the predictions back per view. The pose networks
have no batch-dependent layers (no normalisation, no dropout), so this equals one forward per view up to
float rounding — `tests/test_losses.py` checks it — while launching 1/(1+n) as many kernels.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch


def concat_views(views: Sequence[Mapping[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """[{name: (B_v, ...)}] -> {name: (ΣB_v, ...)} (same keys in every view)."""
    keys = list(views[0])
    for v in views[1:]:
        if list(v) != keys:
            raise ValueError(f"views hold different fields: {keys} vs {list(v)}")
    return {k: torch.cat([v[k] for v in views], dim=0) for k in keys}


def forward_views(fn: Callable[[dict[str, torch.Tensor]], torch.Tensor], views: Sequence[Mapping[str, torch.Tensor]],
                  batched: bool = True, max_batch: int | None = None) -> list[torch.Tensor]:
    """Predictions of `fn` (a batch dict -> (B, ...) tensor) for every view, as one list.

    batched=True: one forward over all views together (chunked by `max_batch` when given);
    batched=False: one forward per view.
    """
    if not views:
        return []
    sizes = [int(next(iter(v.values())).shape[0]) for v in views]
    if not batched:
        return [fn(dict(v)) for v in views]
    joint = concat_views(views)
    total = sum(sizes)
    if max_batch is None or max_batch >= total:
        out = fn(joint)
    else:
        chunks = [fn({k: t[i:i + max_batch] for k, t in joint.items()}) for i in range(0, total, max_batch)]
        out = torch.cat(chunks, dim=0)
    return list(torch.split(out, sizes, dim=0))
