"""Pictures of the held-out data for TensorBoard, made at every validation (`Trainer._validate_and_log`).

For the first held-out pair: the flow the pose network reads (stage 1: the ground-truth flow input; stage 2:
SEA-RAFT's flow) in the Middlebury colours, SEA-RAFT's per-pixel uncertainty U (stage 2), and the pose
network's uncertainty maps `U^T`, `U^R` (mean of their 3 channels; variants with +U). For the first held-out
sequence: a top view of the estimated trajectory over the ground truth, under the protocol of the validation
ATE (per-frame ground-truth scale, Sim(3)), its ATE in the legend. Maps are log-scaled between their 2nd and
98th percentiles (`cuvo.report.maps`).

The two stages' networks are told apart by the prepared batch's keys ("flow_input" for the pose network
alone, "image0" for the full model), the same keys their tasks' `prepare` writes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from cuvo.train.validation import HeldOutSequence, batched


def _forward(model, batch: dict[str, torch.Tensor]):
    """(flow (2,h,w) as the pose network reads it, the model's output) for a batch of one pair."""
    if "flow_input" in batch:
        return batch["flow_input"][0], model(batch["flow_input"], batch["intrinsics_layer"])
    output = model(batch["image0"].to(torch.float32), batch["image1"].to(torch.float32), batch["intrinsics"])
    return output.flow[0], output


def pair_images(flow: torch.Tensor, output) -> dict[str, np.ndarray]:
    """{"flow", "flow_uncertainty" (when the output has SEA-RAFT's U), "uncertainty_T", "uncertainty_R" (+U)}
    as (H,W,3) uint8 images of one pair."""
    from cuvo.flow_viz import flow_to_rgb
    from cuvo.report.maps import log_map_rgb

    images = {"flow": flow_to_rgb(flow.detach().float().cpu())}
    flow_u = getattr(output, "uncertainty", None)
    if flow_u is not None:
        images["flow_uncertainty"] = log_map_rgb(flow_u[0, 0].detach().float().cpu())[0]
    for name in ("uncertainty_T", "uncertainty_R"):
        u = getattr(output, name, None)
        if u is not None:
            images[name] = log_map_rgb(u[0].detach().float().mean(dim=0).cpu())[0]
    return images


def trajectory_image(predict: Callable[[dict], torch.Tensor], sequence: HeldOutSequence,
                     batch_size: int = 32) -> tuple[np.ndarray, float]:
    """(top view (H,W,3) uint8 of the sequence's estimate over its ground truth, the ATE it states (m))."""
    from cuvo.models.pose.encoding import encoding_to_motion
    from cuvo.report.figures import draw_trajectories, pyplot
    from cuvo.trajectory.trajectory import Trajectory

    preds = torch.cat([predict(b).float().cpu() for b in batched(sequence.pairs, batch_size)])
    gt_np = sequence.T_w_c.double().cpu().numpy()
    times = np.arange(len(gt_np), dtype=np.float64)
    gt = Trajectory(times, gt_np)
    est = Trajectory.from_motions(encoding_to_motion(preds.double()).numpy(), T_w_c0=gt_np[0], timestamps=times)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 4.5), dpi=100)
    try:
        ate = draw_trajectories(ax, {"CUVO": est}, gt, protocol="sim3", gt_scale="per-frame")["CUVO"]
        ax.set_title(f"{sequence.name}: per-frame GT scale, Sim(3)", fontsize=9)
        fig.tight_layout()
        fig.canvas.draw()
        image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    finally:
        plt.close(fig)
    return image, float(ate)


@torch.no_grad()
def validation_images(task, model, items: Sequence[dict] | None, sequences: Sequence[HeldOutSequence], device,
                      autocast: Callable, batch_size: int = 32) -> dict[str, np.ndarray]:
    """The images of the module docstring ({name: (H,W,3) uint8}); the model's train/eval mode is kept."""
    from cuvo.train.distributed import unwrap

    module = unwrap(model)
    was_training = module.training
    module.eval()
    images: dict[str, np.ndarray] = {}
    try:
        if items:
            batch = {k: v[None].to(device) for k, v in items[0].items()}
            with autocast():
                flow, output = _forward(module, batch)
            images.update(pair_images(flow, output))
        if sequences:
            def predict(b):
                with autocast():
                    return task.predict(module, {k: v.to(device) for k, v in b.items()})

            images["trajectory"] = trajectory_image(predict, sequences[0], batch_size)[0]
    finally:
        module.train(was_training)
    return images
