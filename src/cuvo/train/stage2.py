"""Stage 2 (paper §IV-A, Fig. 8): the full CUVO (frozen SEA-RAFT + pose network) on images, with image-level
analogy augmentation and the analogous loss.

    from cuvo.train import stage2
    result = stage2.train("configs/stage2.yaml", ["init.checkpoint=runs/stage1"])

- The model is `CUVO(cfg.model.cuvo)`; SEA-RAFT comes from `model.flow_weights` (the official `.pth` or the HF
  `model.safetensors`) and stays frozen (no gradients, eval mode; only the pose network is optimised).
- `init.checkpoint` initialises the pose network's encoder + global heads from a stage-1 checkpoint (our run /
  checkpoint folder or a `.safetensors`) or TartanVO's released `tartanvo_1914.pkl`; the context attention,
  decoder and uncertainty convolutions keep their fresh initialisation. Without it the pose network starts
  from scratch (Table VII's single-stage row).
- Views are image-level: the augmentation transforms the two images (and the motion), SEA-RAFT computes the
  flow of each view (in one batched forward with the original), and the loss compares each view's prediction
  with its transformed motion.
- Images are resized to `model.cuvo.image_size` (448x640 in the paper; 112x160 times an integer d, so the pose
  input stays 112x160): smoke runs use 224x320 (d = 2).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.train.config import TrainConfig
from cuvo.train.datasets import build_pairs, build_val_sequences, make_views_fn
from cuvo.train.inputs import stage2_inputs
from cuvo.train.stage1 import _as_config, load_pose_init
from cuvo.train.task import RunResult, Task
from cuvo.train.trainer import Trainer


class Stage2Task(Task):
    """Stage 2: `CUVO(cfg.model.cuvo)` on image pairs."""

    stage = 2

    def build_model(self) -> nn.Module:
        from cuvo.models.cuvo import CUVO

        flow_net = None
        from cuvo.weights.bundled import REGISTRY

        if self.cfg.model.flow_weights in REGISTRY:  # the flow network of a bundled CUVO model
            from cuvo.weights.checkpoint import load_cuvo

            flow_net = load_cuvo(self.cfg.model.flow_weights).flow_net
            if flow_net.config.name != self.cfg.model.cuvo.flow_variant:
                raise UserError(f"model.flow_weights {self.cfg.model.flow_weights}: SEA-RAFT-{flow_net.config.name}, "
                                f"but model.cuvo.flow_variant is {self.cfg.model.cuvo.flow_variant}")
        elif self.cfg.model.flow_weights:
            from cuvo.weights import load_searaft

            path = Path(self.cfg.model.flow_weights)
            if not path.exists():
                raise UserError(f"model.flow_weights: {path} not found")
            flow_net = load_searaft(path, variant=self.cfg.model.cuvo.flow_variant)
        return CUVO(self.cfg.model.cuvo, flow_net=flow_net)

    def init_weights(self, model: nn.Module) -> None:
        if self.cfg.init.checkpoint:
            load_pose_init(model.pose_net, self.cfg.init.checkpoint, self.cfg.init.source)

    def trainable_parameters(self, model: nn.Module):
        return [p for p in model.pose_net.parameters() if p.requires_grad]

    @property
    def image_size(self) -> tuple[int, int]:
        return tuple(self.cfg.model.cuvo.image_size)

    def prepare(self, sample) -> dict[str, torch.Tensor]:
        return stage2_inputs(sample, self.image_size)

    def predict(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        # images may arrive as bytes (TRAIN_IMAGE_DTYPE): converted here, on the training device
        image0, image1 = batch["image0"].to(torch.float32), batch["image1"].to(torch.float32)
        return model(image0, image1, batch["intrinsics"]).pose

    def views_fn(self):
        return make_views_fn(self.cfg.augment)

    def train_dataset(self):
        return build_pairs(self.cfg.data.train, stage=2, what="data.train")

    def val_dataset(self):
        return build_pairs(self.cfg.data.val, stage=2, what="data.val")

    def val_sequences(self):
        if self.cfg.data.val_sequences is None:
            return []
        return build_val_sequences(self.cfg.data.val_sequences, self.cfg.data.val_sequence_count, self.prepare,
                                   stage=2)


def train(config: TrainConfig | str | Path, overrides=(), run_dir: str | Path | None = None,
          resume: str | Path | None = None, dist_info=None) -> RunResult:
    """Run stage-2 training; returns the `RunResult`."""
    cfg = _as_config(config, overrides)
    if cfg.stage != 2:
        raise UserError(f"stage2.train got a stage-{cfg.stage} config")
    return Trainer(cfg, Stage2Task(cfg), run_dir=run_dir, resume=resume, dist_info=dist_info).fit()


__all__ = ["Stage2Task", "train"]
