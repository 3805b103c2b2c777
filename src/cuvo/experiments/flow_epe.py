"""A model's flow network on real flow ground truth, next to zero flow and OpenCV's DIS.

    cuvo experiment flow-epe --middlebury ../shared/data/middlebury_flow_other

Each scene folder holds `frame10.png`, `frame11.png` and the ground truth `flow10.flo` (Middlebury's layout;
unknown pixels are marked in the file and left out). Estimators:

- zero flow (the EPE is then the mean ground-truth flow length);
- DIS, `ultrafast` and `medium` presets, on the grayscale frames at their own size;
- the model's SEA-RAFT at the frames' own size (padded to a multiple of 8, as SEA-RAFT's evaluation does);
- the model's SEA-RAFT at its network size (`config.image_size`; the frames resized to it, the flow resized back
  and its components rescaled), which is how `cuvo run` feeds it.

Metrics are `cuvo.models.flow.flow_metrics` (EPE, share of pixels with EPE over 1 / 3 px) over the known pixels.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import torch

from cuvo.data.flow_io import flo_valid_mask, read_flo
from cuvo.data.images import decode_image
from cuvo.errors import UserError
from cuvo.models.flow import flow_metrics
from cuvo.models.flow.accelerate import accelerate
from cuvo.vo.dis import dis_flow
from cuvo.vo.frames import image_to_rgb_array

ESTIMATORS = ("zero", "dis ultrafast", "dis medium", "SEA-RAFT (own size)", "SEA-RAFT (network size)")
"""Table rows, in order."""


def find_scenes(root: str | Path) -> list[Path]:
    """The scene folders under `root` (each with frame10.png, frame11.png, flow10.flo), sorted by name."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root}: not a folder of Middlebury scenes")
    scenes = sorted(p for p in root.iterdir() if all((p / n).is_file() for n in ("frame10.png", "frame11.png",
                                                                                   "flow10.flo")))
    if not scenes:
        raise UserError(f"{root}: no scene folder with frame10.png, frame11.png and flow10.flo")
    return scenes


@torch.inference_mode()
def searaft_flow(flow_net, image0: np.ndarray, image1: np.ndarray, iters: int,
                 size: tuple[int, int] | None = None) -> np.ndarray:
    """(H,W,2) flow of `flow_net` from two (H,W,3) uint8 RGB frames, at their own size or resized to `size`
    (H', W') and brought back to (H, W) with the components rescaled."""
    H, W = image0.shape[:2]
    if size is not None:
        image0 = cv2.resize(image0, (size[1], size[0]), interpolation=cv2.INTER_AREA)
        image1 = cv2.resize(image1, (size[1], size[0]), interpolation=cv2.INTER_AREA)
    tensors = [torch.from_numpy(np.ascontiguousarray(im.transpose(2, 0, 1)))[None].float() for im in (image0, image1)]
    flow = accelerate(flow_net, "fp32")(*tensors, iters=iters, intermediate=False).flow[0].permute(1, 2, 0).numpy()
    if size is not None:
        flow = cv2.resize(flow, (W, H), interpolation=cv2.INTER_LINEAR)
        flow = flow * np.array([W / size[1], H / size[0]], np.float32)
    return flow.astype(np.float32)


def evaluate_scene(model, folder: Path) -> dict:
    """{estimator: {"epe", "outlier_1px", "outlier_3px", "n_valid", "seconds"}} on one scene."""
    image0 = image_to_rgb_array(decode_image(folder / "frame10.png"))
    image1 = image_to_rgb_array(decode_image(folder / "frame11.png"))
    gt = read_flo(folder / "flow10.flo")  # (2,H,W)
    valid = flo_valid_mask(gt)
    gt = np.where(valid[None], gt, 0.0).astype(np.float32)
    if gt.shape[1:] != image0.shape[:2]:
        raise UserError(f"{folder}: flow10.flo is {gt.shape[1]}x{gt.shape[2]}, frame10.png {image0.shape[0]}x"
                        f"{image0.shape[1]}")
    iters = model.config.flow_iters
    estimators = {
        "zero": lambda: np.zeros(image0.shape[:2] + (2,), np.float32),
        "dis ultrafast": lambda: dis_flow(image0, image1, "ultrafast"),
        "dis medium": lambda: dis_flow(image0, image1, "medium"),
        "SEA-RAFT (own size)": lambda: searaft_flow(model.flow_net, image0, image1, iters),
        "SEA-RAFT (network size)": lambda: searaft_flow(model.flow_net, image0, image1, iters,
                                                        tuple(model.config.image_size)),
    }
    rows = {}
    for name, estimate in estimators.items():
        start = time.perf_counter()
        flow = estimate()
        seconds = time.perf_counter() - start
        m = flow_metrics(torch.from_numpy(flow.transpose(2, 0, 1).copy()), torch.from_numpy(gt),
                         torch.from_numpy(valid))
        rows[name] = {"epe": m["epe"], "outlier_1px": m["outlier_1px"], "outlier_3px": m["outlier_3px"],
                      "n_valid": m["n_valid"], "seconds": round(seconds, 3)}
    return rows


def markdown_table(per_scene: dict) -> str:
    """Rows = estimators, columns = each scene's EPE and the mean EPE; the mean >1 px outlier share last."""
    scenes = list(per_scene)
    lines = ["| flow | " + " | ".join(f"{s} EPE" for s in scenes) + " | mean EPE [px] | mean > 1 px [%] |",
             "|---|" + "---|" * (len(scenes) + 2)]
    for name in ESTIMATORS:
        epes = [per_scene[s][name]["epe"] for s in scenes]
        outliers = [per_scene[s][name]["outlier_1px"] for s in scenes]
        lines.append(f"| {name} | " + " | ".join(f"{e:.3f}" for e in epes)
                     + f" | {np.mean(epes):.3f} | {np.mean(outliers):.1f} |")
    return "\n".join(lines) + "\n"
