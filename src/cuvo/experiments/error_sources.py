"""Where a CUVO model's trajectory error comes from: the pose network on flow of three origins.

    cuvo experiment error-sources --clip ../shared/data/kitti_odom_06_clip --seeds 5004,5005,5006,5007,5008

For each clip the frames are prepared as the runner prepares them (`cuvo.vo.frames.prepare_frame`: the paper's
field of view at the model's network size) and the same pose network estimates every pair's motion from

- **exact** flow: the renderer's ground truth at the network size (rendered sequences only), moving objects
  included, set to zero where it is undefined (occluded or out of view), as stage 1's training inputs are;
- **DIS** flow: OpenCV's DIS (`cuvo.vo.dis`) on the prepared frames;
- **model** flow: the model's own SEA-RAFT, as `cuvo run` computes it (pairwise). This row is the pure CUVO
  result; its pose network also gets SEA-RAFT's context C and uncertainty U where its variant uses them.

Exact and DIS flow come without C and U, so the pose network runs on them as in stage 1 (context attention
skipped, a constant U; `PoseNetConfig.missing_context` / `missing_uncertainty`). Each chain of unit steps (the
runner's default scale policy) is scored
like `cuvo.experiments.baselines` (ATE after rescaling every step to the ground-truth step length, TartanVO's
protocol, and under Sim(3)); on rendered clips the flow's mean end-point error against the exact flow is given
too (over the pixels whose exact flow is defined). The gap between the exact row and the model row is the flow
network's share of the error, the exact row itself the pose network's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from cuvo.synthetic import SynthConfig, build_world
from cuvo.synthetic.world import render_pair
from cuvo.experiments.baselines import Clip, evaluate_methods, mean_table
from cuvo.models.flow import endpoint_error
from cuvo.models.pose.encoding import encoding_to_motion
from cuvo.trajectory.trajectory import Trajectory
from cuvo.vo.dis import dis_flow_batch, pose_net_on_flow
from cuvo.vo.frames import paper_view, prepare_frame
from cuvo.vo.scale import parse_scale

FLOW_SOURCES = ("exact", "dis", "model")
"""The flow origins, in table order."""


@dataclass
class PreparedClip:
    """A clip at a model's network size."""

    name: str
    timestamps: np.ndarray
    """(N,) seconds."""
    gt: Trajectory
    """The N ground-truth poses."""
    images: torch.Tensor
    """(N,3,H,W) float32 RGB in [0,255] at the network size."""
    intrinsics: torch.Tensor
    """(N,4) float64 `fx, fy, cx, cy` of `images`."""
    exact_flows: torch.Tensor | None = None
    """(N-1,2,H,W) float32 exact flow of each pair at the network size; None for real clips."""
    exact_valid: torch.Tensor | None = None
    """(N-1,H,W) bool: pixels whose exact flow is defined (seen in both frames, not sky)."""


def prepare_clip(clip: Clip, size: tuple[int, int]) -> PreparedClip:
    """The clip's frames prepared for a network of input `size` (H, W), as `VORunner` prepares them."""
    view = paper_view(size)
    images, ks = zip(*(prepare_frame(frame, clip.intrinsics, size, view) for frame in clip.frames))
    return PreparedClip(clip.name, np.asarray(clip.timestamps, np.float64), clip.gt,
                        torch.stack(images).float(), torch.stack(ks))


def render_prepared(seed: int, size: tuple[int, int], style: str = "driving", frames: int = 24,
                    render_size: tuple[int, int] = (448, 640), moving_objects: int = 1) -> tuple[Clip, PreparedClip]:
    """A rendered sequence (the frames of `cuvo.experiments.baselines.render_clip`) and the same sequence prepared
    for `size`, with the exact flow of every pair rendered at the network size with the prepared intrinsics."""
    config = SynthConfig(frames=frames, seed=seed, style=style, width=render_size[1], height=render_size[0],
                         moving_objects=moving_objects).validate()
    world = build_world(config)
    clip = Clip([world.render(i).image for i in range(frames)], np.asarray(world.timestamps, np.float64),
                tuple(float(v) for v in world.intrinsics), Trajectory(world.timestamps, world.T_w_c),
                f"synthetic_{style}_seed{seed}")
    prepared = prepare_clip(clip, size)
    flows, valid = [], []
    for i in range(frames - 1):
        pair = render_pair(world, world.T_w_c[i], world.T_w_c[i + 1], intrinsics=prepared.intrinsics[i].numpy(),
                           size=size, t0=float(i), t1=float(i + 1))
        flows.append(pair.flow.float())
        valid.append(pair.valid.bool())
    prepared.exact_flows, prepared.exact_valid = torch.stack(flows), torch.stack(valid)
    return clip, prepared


def dis_flows(clip: PreparedClip, preset: str = "ultrafast") -> torch.Tensor:
    """(N-1,2,H,W) DIS flow of every pair of the prepared frames."""
    return dis_flow_batch(clip.images[:-1], clip.images[1:], preset)


@torch.inference_mode()
def pose_on_flow(model, flows: torch.Tensor, intrinsics: torch.Tensor, batch_size: int = 8) -> np.ndarray:
    """(M,4,4) float64 motions `T_c0_c1` from the model's pose network on given flow (M,2,H,W) at the network size
    and the first frames' intrinsics (M,4); no context, constant uncertainty (stage 1's inputs)."""
    motions = []
    for start in range(0, len(flows), batch_size):
        out, _, _ = pose_net_on_flow(model, flows[start:start + batch_size].float(),
                                     intrinsics[start:start + batch_size])
        motions.append(encoding_to_motion(out.pose.double()).numpy())
    return np.concatenate(motions)


@torch.inference_mode()
def model_pairs(model, clip: PreparedClip, batch_size: int = 4) -> tuple[np.ndarray, torch.Tensor]:
    """The full model on every pair (`CUVO.encode` once per frame, then `CUVO.pair`: SEA-RAFT and the pose
    network with C and U), pairwise as `cuvo run` in fp32:
    -> (N-1,4,4) float64 motions and (N-1,2,H,W) flow at the network size."""
    motions, flows = [], []
    frames = model.encode(clip.images)
    for start in range(0, len(clip.images) - 1, batch_size):
        stop = min(start + batch_size, len(clip.images) - 1)
        out = model.pair(frames[start:stop], frames[start + 1:stop + 1], clip.intrinsics[start:stop])
        motions.append(encoding_to_motion(out.pose.double()).numpy())
        flows.append(out.flow.float())
    return np.concatenate(motions), torch.cat(flows)


def evaluate_clip(model, clip: PreparedClip, dis_preset: str = "ultrafast") -> dict:
    """{source: {"flow_epe_px": mean EPE vs the exact flow (rendered clips) | None, "seconds": ..., plus the
    `evaluate_methods` protocol entries}} for every available flow source."""
    model = model.eval()
    sources: dict[str, tuple[np.ndarray, torch.Tensor | None, float]] = {}
    if clip.exact_flows is not None:
        start = time.perf_counter()
        # zero where the exact flow is undefined, as stage 1's inputs are (`data.zero_invalid_flow`)
        seen = torch.where(clip.exact_valid[:, None], clip.exact_flows, torch.zeros_like(clip.exact_flows))
        sources["exact"] = (pose_on_flow(model, seen, clip.intrinsics[:-1]), clip.exact_flows,
                            time.perf_counter() - start)
    start = time.perf_counter()
    flows = dis_flows(clip, dis_preset)
    sources["dis"] = (pose_on_flow(model, flows, clip.intrinsics[:-1]), flows, time.perf_counter() - start)
    start = time.perf_counter()
    motions, flows = model_pairs(model, clip)
    sources["model"] = (motions, flows, time.perf_counter() - start)

    unit = parse_scale("unit")  # every row chains unit steps, as `cuvo run` and the baselines experiment do
    trajectories = {name: (Trajectory.from_motions(np.stack([unit.apply(k, step) for k, step in enumerate(m)]),
                                                   timestamps=clip.timestamps),
                           seconds)
                    for name, (m, _, seconds) in sources.items()}
    table = evaluate_methods(trajectories, clip.gt)
    for name, (_, flows, _) in sources.items():
        epe = None
        if clip.exact_flows is not None:
            epe = float(np.mean([endpoint_error(flows[i], clip.exact_flows[i], clip.exact_valid[i])
                                 for i in range(len(flows))]))
        table[name]["flow_epe_px"] = epe
    return table


def mean_over_clips(tables: list[dict]) -> dict:
    """The mean table over several `evaluate_clip` tables with the same sources (EPE averaged where known)."""
    epes = {name: [t[name]["flow_epe_px"] for t in tables] for name in tables[0]}
    stripped = [{name: {k: v for k, v in row.items() if k != "flow_epe_px"} for name, row in t.items()}
                for t in tables]
    out = mean_table(stripped)
    for name, values in epes.items():
        known = [v for v in values if v is not None]
        out[name]["flow_epe_px"] = float(np.mean(known)) if len(known) == len(values) else None
    return out


LABELS = {"exact": "pose network on exact flow", "dis": "pose network on DIS flow",
          "model": "pose network on its own SEA-RAFT flow (pure CUVO)"}


def markdown_rows(table: dict, baselines: dict | None = None) -> str:
    """A markdown table: flow source | flow EPE | ATE tartanvo + gt-scale | ATE sim3 (and the baselines' rows)."""
    lines = ["| flow | flow EPE [px] | ATE tartanvo + gt-scale [m] | ATE sim3 [m] |", "|---|---|---|---|"]
    for name in FLOW_SOURCES:
        if name not in table:
            continue
        row = table[name]
        epe = "–" if row.get("flow_epe_px") is None else f"{row['flow_epe_px']:.3f}"
        lines.append(f"| {LABELS[name]} | {epe} | {row['tartanvo+gt-scale']['ate_rmse']:.4f} | "
                     f"{row['sim3']['ate_rmse']:.4f} |")
    for name, row in (baselines or {}).items():
        lines.append(f"| {name} (reference) | – | {row['tartanvo+gt-scale']['ate_rmse']:.4f} | "
                     f"{row['sim3']['ate_rmse']:.4f} |")
    return "\n".join(lines) + "\n"
