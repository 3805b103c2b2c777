"""Strict copying of a state dict into a module: every weight loader and `PoseNet.load_global_from` use it.

Missing and unexpected keys and shape mismatches raise `WeightsError` listing them (never `strict=False`), and
so do NaN or infinite values. Reading files is `cuvo.weights`' job; this takes mappings only.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from cuvo.errors import WeightsError


def load_strict(module: torch.nn.Module, state_dict: Mapping[str, torch.Tensor], what: str = "model") -> None:
    """Copy `state_dict` into `module`, failing loudly on any missing/unexpected key or shape mismatch.

    The error lists up to 10 offending names of each kind and their total counts.
    """
    expected = module.state_dict()
    missing = sorted(set(expected) - set(state_dict))
    unexpected = sorted(set(state_dict) - set(expected))
    mismatched = sorted(
        f"{k}: file {tuple(state_dict[k].shape)} vs model {tuple(expected[k].shape)}"
        for k in set(expected) & set(state_dict)
        if tuple(state_dict[k].shape) != tuple(expected[k].shape)
    )
    problems = []
    for label, names in (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatches", mismatched)):
        if names:
            shown = ", ".join(names[:10]) + (f", ... ({len(names) - 10} more)" if len(names) > 10 else "")
            problems.append(f"{len(names)} {label}: {shown}")
    if problems:
        raise WeightsError(f"weights do not fit the {what}: " + "; ".join(problems))
    bad = sorted(k for k, v in state_dict.items() if v.is_floating_point() and not torch.isfinite(v).all())
    if bad:
        shown = ", ".join(bad[:5]) + (f", ... ({len(bad) - 5} more)" if len(bad) > 5 else "")
        raise WeightsError(f"weights for the {what} hold NaN or infinite values in {len(bad)} tensor(s): {shown}")
    module.load_state_dict(dict(state_dict), strict=True)
