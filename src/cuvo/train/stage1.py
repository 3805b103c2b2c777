"""Stage 1 (paper §IV-A, Fig. 8): the pose network on ground-truth optical flow, with flow-level analogy
augmentation and the analogous loss.

    from cuvo.train import stage1
    result = stage1.train("configs/smoke/stage1.yaml", overrides=["trainer.max_steps=50"])
    result.final_checkpoint, result.val_metrics["trans_dir_err_deg"]
    stage1.evaluate_pose_net(result.final_checkpoint, held_out_dataset)   # loss, direction/rotation errors

Each training pair is a `PairSample` with `flow`, `valid`, `intrinsics`, `T_c0_c1` (the synthetic flow
sampler, or TartanAir's ground-truth flow); the views (original + augmented) become the pose network's
inputs `[flow·0.05 @1/4, K^c @1/4]` (`cuvo.train.inputs.stage1_inputs`) inside the DataLoader workers, and
the target is the motion in the network encoding. Stage 1 trains the `model.pose` network (the paper: the
baseline = TartanVO's pose network, without context or uncertainty, which stage 1 does not have).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from cuvo.errors import UserError
from cuvo.train.config import TrainConfig, load_config
from cuvo.train.datasets import build_pairs, build_val_sequences, make_views_fn
from cuvo.train.inputs import stage1_inputs
from cuvo.train.task import RunResult, Task
from cuvo.train.trainer import Trainer
from cuvo.train.validation import evaluate_pose_net


class Stage1Task(Task):
    """Stage 1: `PoseNet(cfg.model.pose)` on ground-truth flow."""

    stage = 1

    def build_model(self) -> nn.Module:
        from cuvo.models.pose.posenet import PoseNet

        return PoseNet(self.cfg.model.pose)

    def has_unused_parameters(self) -> bool:
        # without context features (stage 1 has none) the context attention of a +C pose network is skipped
        return self.cfg.model.pose.use_context

    def init_weights(self, model: nn.Module) -> None:
        if self.cfg.init.checkpoint:
            load_pose_init(model, self.cfg.init.checkpoint, self.cfg.init.source)

    def prepare(self, sample) -> dict[str, torch.Tensor]:
        return stage1_inputs(sample, tuple(self.cfg.model.network_size), self.cfg.data.zero_invalid_flow)

    def predict(self, model: nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return model(batch["flow_input"], batch["intrinsics_layer"]).pose

    def views_fn(self):
        resize_to = None
        if self.cfg.augment.resolution == "pose":
            from cuvo.train.inputs import network_downscale

            H, W = self.cfg.model.network_size
            downscale = network_downscale((H, W))
            resize_to = (H // downscale, W // downscale)
        return make_views_fn(self.cfg.augment, resize_to)

    def train_dataset(self):
        return build_pairs(self.cfg.data.train, stage=1, what="data.train")

    def val_dataset(self):
        return build_pairs(self.cfg.data.val, stage=1, what="data.val")

    def val_sequences(self):
        if self.cfg.data.val_sequences is None:
            return []
        return build_val_sequences(self.cfg.data.val_sequences, self.cfg.data.val_sequence_count, self.prepare,
                                   stage=1)


def load_pose_init(pose_net: nn.Module, source: str, kind: str = "auto") -> None:
    """Initialise a `PoseNet` from `source`: our checkpoint (run/checkpoint folder or .safetensors: the full
    pose network when it fits, else its encoder + global heads) or TartanVO's released weights (encoder +
    global heads; `tartanvo_1914.pkl`)."""
    from cuvo.train.checkpoint import load_model_weights
    from cuvo.models.state_dict import load_strict
    from cuvo.weights.tartanvo import posenet_state_dict

    path = Path(source)
    if not path.exists():
        raise UserError(f"init.checkpoint: {path} not found")
    if kind == "tartanvo" or (kind == "auto" and path.is_file() and path.suffix in (".pkl", ".pth", ".pt", ".tar")):
        pose_net.load_global_from(posenet_state_dict(path, extra="ignore"))
        return
    weights = load_model_weights(path)
    if any(k.startswith("pose_net.") for k in weights):  # a stage-2 CUVO checkpoint
        weights = {k[len("pose_net."):]: v for k, v in weights.items() if k.startswith("pose_net.")}
    if set(weights) == set(pose_net.state_dict()):
        load_strict(pose_net, weights, what="pose network")
    else:
        pose_net.load_global_from(posenet_state_dict(weights, extra="ignore"))


def _as_config(config: TrainConfig | str | Path, overrides=()) -> TrainConfig:
    if isinstance(config, TrainConfig):
        if overrides:
            from cuvo.train.config import config_from_dict

            return config_from_dict(config.to_dict(), "config", overrides)
        return config
    return load_config(config, list(overrides))


def train(config: TrainConfig | str | Path, overrides=(), run_dir: str | Path | None = None,
          resume: str | Path | None = None, dist_info=None) -> RunResult:
    """Run stage-1 training; returns the `RunResult` (run folder, metrics, final checkpoint)."""
    cfg = _as_config(config, overrides)
    if cfg.stage != 1:
        raise UserError(f"stage1.train got a stage-{cfg.stage} config")
    return Trainer(cfg, Stage1Task(cfg), run_dir=run_dir, resume=resume, dist_info=dist_info).fit()


__all__ = ["Stage1Task", "train", "evaluate_pose_net", "load_pose_init"]
