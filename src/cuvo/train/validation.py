"""Held-out evaluation during and after training.

- `evaluate_pairs(predict, batches, loss_cfg)`: the base loss (Eq. 20, no augmentation) over held-out pairs,
  its two terms, the mean/median angle between predicted and true translation directions (degrees) and the
  mean/median rotation error (geodesic angle of `R̂ᵀR`, degrees).
- `evaluate_sequences(predict, sequences)`: ATE on held-out sequences. The network's motions are chained into a
  trajectory, every step is rescaled to the ground-truth step length (monocular VO has no scale; TartanVO's
  test protocol, `cuvo.trajectory.align.rescale_per_frame`), aligned to the ground truth with Sim(3) Umeyama,
  and the RMSE of the position errors is reported (metres; mean over sequences, and per sequence).
- `evaluate_pose_net(checkpoint, held_out)`: the same pair metrics for a stage-1 checkpoint (a run folder,
  checkpoint folder or weights file) on a held-out dataset of `PairSample`s with ground-truth flow.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from cuvo.geometry.so3 import rotation_angle
from cuvo.losses import pose_loss_per_sample, translation_direction_error_deg
from cuvo.models.pose.encoding import encoding_to_motion


@dataclass
class HeldOutSequence:
    """One held-out sequence: prepared consecutive pairs and the ground-truth trajectory."""

    name: str
    """Sequence name (for the per-sequence metric)."""
    pairs: list[dict[str, torch.Tensor]]
    """N-1 prepared (unbatched) network inputs of the pairs (i, i+1), as the task's `prepare_fn` makes them."""
    T_w_c: torch.Tensor
    """(N,4,4) float64 ground-truth camera-to-world poses."""


FLIPPED_DEG = 90.0
"""A predicted translation more than this far from the true direction counts as pointing backwards."""

def rotation_error_deg(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(B,6), (B,6) encodings -> (B,) geodesic angle between the two rotations, degrees."""
    R_hat = encoding_to_motion(pred.double())[:, :3, :3]
    R = encoding_to_motion(target.double())[:, :3, :3]
    return torch.rad2deg(rotation_angle(R_hat.transpose(-1, -2) @ R))


def _stack(batch: Sequence[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {k: torch.stack([b[k] for b in batch]) for k in batch[0]}


@torch.no_grad()
def evaluate_pairs(predict: Callable[[dict], torch.Tensor], batches: Iterable[dict[str, torch.Tensor]],
                   eps: float = 1e-6, trans_weight: float = 1.0, rot_weight: float = 1.0,
                   trans_distance: str = "l1") -> dict[str, float]:
    """Metrics over held-out batches (each a dict with a "target" (B,6) and the network inputs).

    Returns loss, loss_trans, loss_rot (batch means of Eq. 20 and its terms), trans_dir_err_deg (mean),
    trans_dir_err_median_deg, trans_flipped_fraction (the share of pairs whose predicted translation points
    more than 90 degrees away from the true one: a forward/backward mix-up, which a trajectory pays for with
    twice the step; meaningless for pairs that do not move), rot_err_deg (mean), rot_err_median_deg and pairs
    (how many).
    """
    trans_all, rot_all, dir_all, roterr_all = [], [], [], []
    for batch in batches:
        target = batch["target"]
        pred = predict(batch).float()
        target = target.to(pred.device).float()
        t, r = pose_loss_per_sample(pred, target, eps, trans_distance)
        trans_all.append(t.cpu())
        rot_all.append(r.cpu())
        dir_all.append(translation_direction_error_deg(pred, target, eps).cpu())
        roterr_all.append(rotation_error_deg(pred, target).cpu())
    if not trans_all:
        return {}
    trans, rot = torch.cat(trans_all).double(), torch.cat(rot_all).double()
    direction, roterr = torch.cat(dir_all), torch.cat(roterr_all)
    return {
        "loss": float((trans_weight * trans + rot_weight * rot).mean()),
        "loss_trans": float(trans.mean()),
        "loss_rot": float(rot.mean()),
        "trans_dir_err_deg": float(direction.mean()),
        "trans_dir_err_median_deg": float(direction.median()),
        "trans_flipped_fraction": float((direction > FLIPPED_DEG).double().mean()),
        "rot_err_deg": float(roterr.mean()),
        "rot_err_median_deg": float(roterr.median()),
        "pairs": int(trans.numel()),
    }


def batched(items: Sequence[dict[str, torch.Tensor]], batch_size: int):
    """Stack a list of prepared unbatched items into batches of `batch_size`."""
    for i in range(0, len(items), batch_size):
        yield _stack(items[i:i + batch_size])


def sequence_ate(pred_encodings: torch.Tensor, T_w_c: torch.Tensor) -> float:
    """ATE RMSE (m) of one sequence: (N-1,6) predicted encodings of the consecutive pairs, (N,4,4) ground truth.

    Steps rescaled to the ground-truth lengths, then Sim(3)-aligned (see the module docstring).
    """
    from cuvo.trajectory.align import align_sim3, rescale_per_frame
    from cuvo.trajectory.metrics import ate
    from cuvo.trajectory.trajectory import Trajectory

    gt_np = T_w_c.double().cpu().numpy()
    motions = encoding_to_motion(pred_encodings.double().cpu()).numpy()
    gt = Trajectory(np.arange(len(gt_np), dtype=np.float64), gt_np)
    est = Trajectory.from_motions(motions, T_w_c0=gt_np[0])
    est = rescale_per_frame(est, gt)
    try:
        est = align_sim3(est, gt).apply(est)
    except Exception:  # degenerate (e.g. all-zero predicted steps): report the unaligned error
        pass
    return float(ate(est, gt).stats.rmse)


@torch.no_grad()
def evaluate_sequences(predict: Callable[[dict], torch.Tensor], sequences: Sequence[HeldOutSequence],
                       batch_size: int = 32) -> dict[str, float]:
    """{"ate": mean over sequences, "ate/<name>": per sequence} (metres, after per-frame GT scale + Sim(3)),
    and "seq_trans_flipped_fraction": the share of the sequences' steps whose predicted translation points
    more than 90 degrees away from the true one (when the pairs carry their "target")."""
    out: dict[str, float] = {}
    values, flipped, steps = [], 0, 0
    for seq in sequences:
        preds = torch.cat([predict(b).float().cpu() for b in batched(seq.pairs, batch_size)])
        value = sequence_ate(preds, seq.T_w_c)
        out[f"ate/{seq.name}"] = value
        values.append(value)
        if seq.pairs and "target" in seq.pairs[0]:
            targets = torch.stack([pair["target"] for pair in seq.pairs]).float()
            flipped += int((translation_direction_error_deg(preds, targets) > FLIPPED_DEG).sum())
            steps += len(targets)
    if values:
        out["ate"] = float(np.mean(values))
    if steps:
        out["seq_trans_flipped_fraction"] = flipped / steps
    return out


def evaluate_pose_net(checkpoint, held_out, batch_size: int = 64, device: str = "cpu",
                      network_size: tuple[int, int] | None = None, pose_config=None) -> dict[str, float]:
    """Pair metrics of a stage-1 pose network on held-out ground-truth-flow pairs.

    Args:
        checkpoint: a run folder, checkpoint folder, `.safetensors` file, or a `PoseNet` module.
        held_out: a Dataset (or list) of unbatched `PairSample`s with flow.
        network_size: the network size the flow is declared at (default: the checkpoint config's, else 448x640).
        pose_config: the `PoseNetConfig` (default: from the checkpoint's config, else the baseline).
    Returns the dict of `evaluate_pairs` (loss, translation-direction error in degrees, rotation error, ...).
    """
    from cuvo.models.pose.config import PoseNetConfig
    from cuvo.models.pose.posenet import PoseNet
    from cuvo.train.inputs import stage1_inputs

    loss_kw = {}
    if isinstance(checkpoint, torch.nn.Module):
        net = checkpoint
        network_size = network_size or (448, 640)
    else:
        from pathlib import Path

        from cuvo.train.checkpoint import load_checkpoint, resolve_checkpoint
        from cuvo.train.config import config_from_yaml_text

        path = Path(checkpoint)
        if path.is_file():
            from cuvo.train.checkpoint import load_model_weights

            weights, cfg = load_model_weights(path), None
        else:
            ckpt = load_checkpoint(resolve_checkpoint(path))
            weights, cfg = ckpt.model, config_from_yaml_text(ckpt.config_yaml, str(ckpt.path / "config.yaml"))
        if cfg is not None:
            pose_config = pose_config or cfg.model.pose
            network_size = network_size or tuple(cfg.model.network_size)
            loss_kw = {"eps": cfg.loss.eps, "trans_weight": cfg.loss.trans_weight, "rot_weight": cfg.loss.rot_weight,
                       "trans_distance": cfg.loss.trans_distance}
        net = PoseNet(pose_config or PoseNetConfig.for_variant("baseline"))
        from cuvo.models.state_dict import load_strict

        load_strict(net, weights, what="pose network")
        network_size = network_size or (448, 640)
    net = net.to(device).eval()
    items = [stage1_inputs(held_out[i], network_size) for i in range(len(held_out))]

    def predict(batch):
        return net(batch["flow_input"].to(device), batch["intrinsics_layer"].to(device)).pose

    return evaluate_pairs(predict, batched(items, batch_size), **loss_kw)

