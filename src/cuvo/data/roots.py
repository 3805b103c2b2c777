"""Where the datasets live: an explicit root, the config, or `CUVO_DATA_ROOT`.

`dataset_root(name, root=None, config=None)` returns, first that applies:
1. `root` when given;
2. `config["data"]["roots"][name]` (or `config["roots"][name]`) — a per-dataset path;
3. `config["data"]["root"]` (or `config["data_root"]`) joined with the dataset's default folder name;
4. `$CUVO_DATA_ROOT` joined with the default folder name (`DEFAULT_FOLDERS`, e.g. `kitti`, `tartanair`).
Relative paths in a config are taken relative to the current directory. The path is not required to
exist here: adapters and `cuvo data check` say what is missing.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

from cuvo.errors import UserError

ENV_VAR = "CUVO_DATA_ROOT"

DEFAULT_FOLDERS = {
    "tartanair": "tartanair",
    "tartanair_test": "tartanair_test",
    "kitti": "kitti",
    "tum": "tum",
    "euroc": "euroc",
    "eth3d": "eth3d",
}
"""Folder of each dataset under a common data root."""


def _get(mapping: Any, *keys: str) -> Any:
    for key in keys:
        if not isinstance(mapping, Mapping) or key not in mapping:
            return None
        mapping = mapping[key]
    return mapping


def dataset_root(name: str, root: str | os.PathLike | None = None, config: Mapping | None = None) -> Path:
    """The root folder of dataset `name` (see the module docstring); raises UserError when nothing says."""
    if root is not None:
        return Path(root).expanduser()
    folder = DEFAULT_FOLDERS.get(name, name)
    per_dataset = _get(config, "data", "roots", name) or _get(config, "roots", name)
    if per_dataset:
        return Path(str(per_dataset)).expanduser()
    common = _get(config, "data", "root") or _get(config, "data_root")
    if common:
        return Path(str(common)).expanduser() / folder
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser() / folder
    raise UserError(f"no root for dataset '{name}': pass --root DIR, set data.roots.{name} or data.root in the "
                    f"config, or set {ENV_VAR} (then {ENV_VAR}/{folder} is used)")
