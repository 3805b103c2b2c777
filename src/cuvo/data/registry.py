"""Dataset name -> adapter module.

Every adapter module defines `NAME`, `DESCRIPTION`, `LAYOUT` (the expected tree, printed by
`cuvo data check`), `list_sequences(root) -> list[str]` and `open_sequence(root, sequence, **options) ->
FrameSequence`. The TartanAir training adapter also has the pair Dataset `TartanAirPairs`.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

from cuvo.errors import UserError

ADAPTERS = {
    "tartanair": "cuvo.data.tartanair",
    "tartanair_test": "cuvo.data.tartanair_testset",
    "kitti": "cuvo.data.kitti",
    "tum": "cuvo.data.tum",
    "euroc": "cuvo.data.euroc",
    "eth3d": "cuvo.data.eth3d",
    "folder": "cuvo.data.folder",
    "video": "cuvo.data.video",
}

ALIASES = {"tartanair-test": "tartanair_test", "tum-rgbd": "tum", "tum_rgbd": "tum", "eth3d-slam": "eth3d",
           "eth3d_slam": "eth3d", "kitti_odometry": "kitti", "kitti-odometry": "kitti", "images": "folder"}


def dataset_names() -> list[str]:
    return list(ADAPTERS)


def get_adapter(name: str) -> ModuleType:
    """The adapter module for a dataset name (case-insensitive, a few aliases)."""
    key = ALIASES.get(name.lower(), name.lower())
    if key not in ADAPTERS:
        raise UserError(f"unknown dataset '{name}'; known: {', '.join(ADAPTERS)}")
    return importlib.import_module(ADAPTERS[key])


def open_sequence(dataset: str, root: str | os.PathLike, sequence: str | None = None, **options):
    """`get_adapter(dataset).open_sequence(root, sequence, **options)`."""
    return get_adapter(dataset).open_sequence(root, sequence, **options)
