"""Assemble the bundled CPU model from its two trained parts (the command behind the bundled folder).

    python -m cuvo.train.flow_pretrain --out runs/bundled/searaft_s_synth.safetensors --size 112x160 ...
    cuvo train --config configs/bundled/stage1.yaml
    python -m cuvo.weights.build_bundled --flow runs/bundled/searaft_s_synth.safetensors \
        --pose runs/bundled_stage1 --card card.md --out src/cuvo/weights/bundled/cuvo_synthetic

    # any CUVO checkpoint (e.g. a stage-2 run) as the bundled folder, its file copied byte for byte
    python -m cuvo.weights.build_bundled --checkpoint runs/stage2/best.safetensors --card card.md \
        --out src/cuvo/weights/bundled/cuvo_synthetic

`--out` is a Hugging Face-layout folder (`cuvo.weights.pretrained`: `model.safetensors`, `config.json`, the
`README.md` model card with YAML front matter around the text of `--card`). The printed sha256 goes into
`REGISTRY` in `cuvo/weights/bundled.py`. Assembled weights are stored in float16 (the file must stay under
40 MB) and loaded back into float32.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cuvo.models.cuvo import CUVO, CUVOConfig
from cuvo.models.pose.config import PoseNetConfig
from cuvo.models.state_dict import load_strict
from cuvo.weights import load_searaft
from cuvo.weights.config_json import WEIGHTS_FILE
from cuvo.weights.pretrained import convert_checkpoint, save_pretrained
from cuvo.weights.safe_load import read_tensor_file, sha256_file, unwrap_state_dict

IMAGE_SIZE = (112, 160)
"""Flow-network input of the bundled model: 1/4 of the paper's 448x640 in each axis, so SEA-RAFT costs 1/16."""
WIDTH_MULTIPLIER = 0.5
"""Pose-network widths relative to TartanVO's (see `PoseNetConfig.for_variant`)."""


def bundled_config(variant: str = "baseline") -> CUVOConfig:
    """The CUVO configuration of the bundled model."""
    pose = PoseNetConfig.for_variant(variant, width_multiplier=WIDTH_MULTIPLIER)
    return CUVOConfig(variant=variant, flow_variant="S", flow_iters=4, image_size=IMAGE_SIZE, pose=pose)


def _pose_state(source: Path) -> dict:
    path = source / "model.safetensors" if source.is_dir() else source
    if source.is_dir() and not path.exists():
        candidates = sorted(source.glob("**/model.safetensors"), key=lambda p: p.stat().st_mtime)
        if not candidates:
            raise FileNotFoundError(f"{source}: no model.safetensors in the run folder")
        path = candidates[-1]
    state = unwrap_state_dict(read_tensor_file(path))
    for prefix in ("pose_net.", "module.", "model."):
        if all(k.startswith(prefix) for k in state):
            state = {k[len(prefix):]: v for k, v in state.items()}
    return state


def assemble(flow_path: Path, pose_source: Path, variant: str = "baseline") -> CUVO:
    """CUVO (bundled configuration) with SEA-RAFT from `flow_path` and the pose network from a stage-1 run."""
    model = CUVO(bundled_config(variant), flow_net=load_searaft(flow_path, variant="S"))
    load_strict(model.pose_net, _pose_state(pose_source), what="bundled pose network")
    return model.eval()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="build the bundled CUVO weights folder (Hugging Face layout)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--flow", type=Path, help="SEA-RAFT-S weights (flow_pretrain output); with --pose")
    source.add_argument("--checkpoint", type=Path, help="an existing CUVO checkpoint, copied unchanged")
    parser.add_argument("--pose", type=Path, help="stage-1 run folder or pose-network checkpoint (with --flow)")
    parser.add_argument("--out", type=Path, required=True, help="output folder (model.safetensors, config.json, README.md)")
    parser.add_argument("--card", type=Path, default=None, help="model card text (Markdown, without front matter)")
    parser.add_argument("--name", default=None, help="model name in the card (default: the folder name)")
    parser.add_argument("--variant", default="baseline")
    parser.add_argument("--metadata", default="{}", help="JSON of extra metadata (training facts)")
    parser.add_argument("--overwrite", action="store_true", help="replace the files of an existing folder")
    args = parser.parse_args(argv)
    card = args.card.read_text(encoding="utf-8") if args.card else None
    if args.checkpoint is not None:
        folder = convert_checkpoint(args.checkpoint, args.out, name=args.name, card_text=card, overwrite=args.overwrite)
    else:
        if args.pose is None:
            parser.error("--flow needs --pose")
        model = assemble(args.flow, args.pose, args.variant)
        model.half()  # storage only: load_cuvo copies into a float32 model
        folder = save_pretrained(model, args.out, name=args.name, card_text=card, overwrite=args.overwrite,
                                 metadata={"training": args.metadata, "dtype": "float16"})
    weights = folder / WEIGHTS_FILE
    size_mb = weights.stat().st_size / 1e6
    print(json.dumps({"path": str(folder), "size_mb": round(size_mb, 2), "sha256": sha256_file(weights)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
