"""Hugging Face layout for CUVO weights: one folder per model, as `from_pretrained` expects it.

    <folder>/
        model.safetensors   a CUVO checkpoint (`cuvo.weights.checkpoint`: state dict + `cuvo_config` metadata)
        config.json         {"model_type": "cuvo", "cuvo_config": {...}, "network_size": [H, W],
                             "weights_sha256": "<hex of model.safetensors>", ...}
        README.md           model card: YAML front matter (license, library_name, tags) + text

    save_pretrained(model, "my_model/", card_text="...")       # from any CUVO model
    convert_checkpoint("best.safetensors", "my_model/")        # from a checkpoint file, bytes unchanged
    cuvo.VO.from_pretrained("my_model/")                       # or VO("my_model/"), load_cuvo("my_model/")
    cuvo.VO.from_pretrained("user/cuvo-kitti", hub=True)       # Hugging Face Hub (needs huggingface_hub)

`config.json` is the configuration a loader reads first; the same configuration stays in the safetensors
metadata so the file alone also loads. `weights_sha256` is checked before the weights are read. The hub path is
used only when asked for (`hub=True`) and only when `huggingface_hub` is installed.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import yaml

from cuvo.errors import UserError, WeightsError
from cuvo.models.provenance import weights_record
from cuvo.weights.checkpoint import load_cuvo, save_cuvo_checkpoint
from cuvo.weights.config_json import CARD_FILE, CONFIG_FILE, FILES, WEIGHTS_FILE, config_record, is_pretrained_folder
from cuvo.weights.safe_load import sha256_file

CARD_TAGS = ("visual-odometry", "monocular", "optical-flow", "pose-estimation", "pytorch", "safetensors")


# -- model card ----------------------------------------------------------------------------------------


def card_front_matter(name: str, config, extra: dict | None = None) -> dict:
    """The YAML front matter of a CUVO model card (Hugging Face model-card metadata)."""
    matter = {"license": "mit", "library_name": "cuvo", "tags": list(CARD_TAGS),
              "model_name": name, "cuvo_variant": config.variant, "flow_variant": f"SEA-RAFT-{config.flow_variant}",
              "network_size": f"{config.image_size[0]}x{config.image_size[1]}"}
    matter.update(extra or {})
    return matter


def render_card(front_matter: dict, body: str) -> str:
    """`---\\n<yaml>---\\n\\n<body>`."""
    return "---\n" + yaml.safe_dump(front_matter, sort_keys=False) + "---\n\n" + body.lstrip()


def read_card(path: str | os.PathLike) -> tuple[dict, str]:
    """(front matter, body) of a model card; a card without front matter is an error."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if not text.startswith("---\n"):
        raise WeightsError(f"{path}: the model card has no YAML front matter (must start with '---')")
    head, sep, body = text[4:].partition("\n---\n")
    if not sep:
        raise WeightsError(f"{path}: the YAML front matter is not closed by '---'")
    try:
        matter = yaml.safe_load(head) or {}
    except yaml.YAMLError as exc:
        raise WeightsError(f"{path}: invalid YAML front matter ({exc})") from None
    if not isinstance(matter, dict):
        raise WeightsError(f"{path}: the front matter must be a mapping")
    return matter, body.lstrip("\n")


def _default_body(name: str, config) -> str:
    return (f"# {name}\n\nA CUVO model (variant `{config.variant}`, SEA-RAFT-{config.flow_variant}, network "
            f"{config.image_size[0]}x{config.image_size[1]}) for the `cuvo` package.\n\n"
            f"```python\nimport cuvo\nvo = cuvo.VO.from_pretrained(\"{name}\")\n"
            f"result = vo.run(\"frames/\", intrinsics=(fx, fy, cx, cy))\n```\n")


# -- writing -------------------------------------------------------------------------------------------


def _prepare_folder(folder: Path, overwrite: bool) -> Path:
    existing = [name for name in FILES if (folder / name).exists()]
    if existing and not overwrite:
        raise UserError(f"{folder}: already holds {', '.join(existing)}; pass overwrite or another folder")
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{folder}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _write_sidecars(folder: Path, name: str, config, network_size, card_text: str | None,
                    card_extra: dict | None, extra: dict | None) -> Path:
    sha = sha256_file(folder / WEIGHTS_FILE)
    record = config_record(config, network_size, sha, extra)
    (folder / CONFIG_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    body = card_text if card_text is not None else _default_body(name, config)
    matter = card_front_matter(name, config, dict(card_extra or {}, weights_sha256=sha))
    (folder / CARD_FILE).write_text(render_card(matter, body), encoding="utf-8")
    return folder


def save_pretrained(model, folder: str | os.PathLike, name: str | None = None, card_text: str | None = None,
                    metadata: dict | None = None, card_extra: dict | None = None, overwrite: bool = False) -> Path:
    """Write `model` (a `CUVO`) as a Hugging Face-layout folder. `card_text` is the model card's body (default:
    a short generic one); `metadata` goes into the safetensors metadata. Returns the folder."""
    folder = _prepare_folder(Path(folder), overwrite)
    save_cuvo_checkpoint(model, folder / WEIGHTS_FILE, metadata=metadata)
    size = weights_record(model).network_size
    return _write_sidecars(folder, name or folder.name, model.config, size, card_text, card_extra, None)


def convert_checkpoint(checkpoint: str | os.PathLike, folder: str | os.PathLike, name: str | None = None,
                       card_text: str | None = None, card_extra: dict | None = None, overwrite: bool = False) -> Path:
    """A CUVO checkpoint file -> a Hugging Face-layout folder; `model.safetensors` is a byte copy (same
    sha256), `config.json` and the card come from the configuration the checkpoint loads with."""
    checkpoint = Path(checkpoint)
    model = load_cuvo(checkpoint)  # refuses files that do not load, before anything is written
    folder = _prepare_folder(Path(folder), overwrite)
    target = folder / WEIGHTS_FILE
    if checkpoint.resolve() != target.resolve():
        tmp = target.with_name(target.name + ".tmp")
        shutil.copyfile(checkpoint, tmp)
        os.replace(tmp, target)
    if sha256_file(target) != model.weights_record.sha256:
        raise WeightsError(f"{target}: the copy differs from {checkpoint}")
    size = model.weights_record.network_size
    return _write_sidecars(folder, name or folder.name, model.config, size, card_text, card_extra, None)


# -- reading -------------------------------------------------------------------------------------------


def resolve_pretrained(name_or_path, hub: bool = False, revision: str | None = None,
                       cache_dir: str | os.PathLike | None = None):
    """What `load_cuvo` opens for `name_or_path`: unchanged without `hub`; with `hub=True`, the local folder
    `huggingface_hub.snapshot_download` gives for the repository id (only the files of the layout)."""
    if not hub:
        return name_or_path
    try:
        import huggingface_hub  # optional: only the hub path needs it
    except ImportError:
        raise UserError("hub=True needs the huggingface_hub package (pip install huggingface_hub); "
                        "or download the folder and pass its path") from None
    try:
        folder = huggingface_hub.snapshot_download(repo_id=str(name_or_path), revision=revision,
                                                   allow_patterns=list(FILES), cache_dir=cache_dir)
    except Exception as exc:  # the hub's own errors (network, unknown repository, auth) in one line
        raise UserError(f"Hugging Face Hub {name_or_path}: {type(exc).__name__}: {exc}") from None
    if not is_pretrained_folder(folder):
        raise WeightsError(f"Hugging Face Hub {name_or_path}: the repository has no {WEIGHTS_FILE} + {CONFIG_FILE}")
    return Path(folder)


def load_model(weights, flow_weights=None, expected_sha256: str | None = None):
    """`load_cuvo` for every accepted source (bundled name, checkpoint, run folder, Hugging Face folder)."""
    return load_cuvo(weights, flow_weights=flow_weights, expected_sha256=expected_sha256)

