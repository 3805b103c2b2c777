"""Figures like the paper's Fig. 9, and the plots `cuvo run` / `cuvo demo` write.

- `plot_trajectories`: top view of one or more estimates (each aligned to the ground truth under a named
  protocol when there is one) over the ground truth;
- `plot_uncertainty_series`: the per-frame uncertainties of `uncertainty.txt` over time;
- `pair_visuals`: one image pair through a CUVO model -> the cropped image, the first-layer feature maps of the
  pose network (a forward hook on `pose_net.firstconv`) and the pose uncertainty map (mean of U^T and U^R,
  or SEA-RAFT's U for variants without the local branch);
- `plot_uncertainty_map`: image + flow uncertainty U + pose uncertainty map, side by side;
- `fig9`: rows of [trajectory | image | 3 feature maps | uncertainty map], the layout of Fig. 9.

Everything renders with matplotlib's Agg backend and returns the written path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from cuvo.errors import UserError

COLORS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures are files here)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path, dpi: int) -> Path:
    """Write `fig` to `path` and close it; an unwritable path is a one-line `UserError`."""
    plt = pyplot()
    out = Path(path)
    try:
        fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise UserError(f"{out}: cannot write figure ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)
    return out


def top_view_axes(traj) -> tuple[int, int]:
    """The two world axes of a top view: drops the world axis closest to the cameras' mean "down" direction
    (the OpenCV camera y axis: world y for KITTI and camera-started estimates, -z for TUM/EuRoC worlds);
    a trajectory whose cameras give no clear vertical drops its axis of least spread."""
    R = np.asarray(traj.T_w_c)[:, :3, :3]
    down = R[:, :, 1].mean(axis=0)
    if np.linalg.norm(down) > 0.5:
        vertical = int(np.argmax(np.abs(down)))
    else:
        vertical = int(np.argmin(np.ptp(np.asarray(traj.positions), axis=0)))
    keep = [a for a in range(3) if a != vertical]
    return keep[0], keep[1]


def align_to_ground_truth(est, gt, protocol: str = "sim3", gt_scale: str = "none"):
    """(aligned estimate, matched ground truth, ATE rmse) under `protocol` (`cuvo.trajectory.protocols`)."""
    from cuvo.trajectory.associate import pose_pairing
    from cuvo.trajectory.protocols import evaluate_pair

    # trajectories in memory carry their timestamps (frame numbers included)
    match = pose_pairing(False, False, est.num_poses, gt.num_poses)
    result = evaluate_pair(est, gt, protocol=protocol, gt_scale=gt_scale, match=match)
    return result.est_aligned, result.gt_matched, float(result.ate.rmse)


def draw_trajectories(ax, estimates: dict, gt=None, protocol: str = "sim3", gt_scale: str = "none",
                      legend: bool = True) -> dict:
    """Draw a top view into `ax`; returns {name: ATE rmse or None}."""
    ates, curves, matched_gt = {}, [], None
    for name, est in estimates.items():
        if gt is not None:
            aligned, matched, rmse = align_to_ground_truth(est, gt, protocol, gt_scale)
            matched_gt = matched if matched_gt is None or len(matched) > len(matched_gt) else matched_gt
            ates[name] = rmse
            curves.append((aligned, f"{name} (ATE {rmse:.3f} m)"))
        else:
            ates[name] = None
            curves.append((est, name))
    a, b = top_view_axes(matched_gt if matched_gt is not None else curves[0][0])
    names = "xyz"
    if matched_gt is not None:
        ax.plot(matched_gt.positions[:, a], matched_gt.positions[:, b], "-", color="0.2", lw=2.0, label="ground truth")
        ax.plot(matched_gt.positions[0, a], matched_gt.positions[0, b], "o", color="0.2", ms=5)
    for (traj, label), color in zip(curves, COLORS):
        ax.plot(traj.positions[:, a], traj.positions[:, b], "-", color=color, lw=1.2, label=label)
    ax.set_xlabel(f"{names[a]} [m]" if gt is not None else f"{names[a]}")
    ax.set_ylabel(f"{names[b]} [m]" if gt is not None else f"{names[b]}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="best", fontsize=8)
    return ates


def plot_trajectories(path, estimates: dict, gt=None, protocol: str = "sim3", gt_scale: str = "none",
                      title: str | None = None, dpi: int = 120) -> Path:
    """Top view of `estimates` ({name: Trajectory}) over `gt` (aligned under `protocol`), to a PNG."""
    if not estimates:
        raise UserError("plot_trajectories: nothing to plot")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    draw_trajectories(ax, estimates, gt, protocol, gt_scale)
    if title is None:
        title = (f"top view, estimates aligned to ground truth ({protocol}" +
                 (", gt-scale per-frame)" if gt_scale == "per-frame" else ")")) if gt is not None else \
            "top view (monocular: arbitrary scale and world frame)"
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def plot_uncertainty_series(path, timestamps, values, title: str | None = None, dpi: int = 120) -> Path:
    """Per-frame uncertainties ((N,) timestamps, (N,7) `u_tx..u_rz, flow_u` as in `uncertainty.txt`)."""
    plt = pyplot()
    t = np.asarray(timestamps, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64).reshape(len(t), -1)
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    labels = ("t_x", "t_y", "t_z", "r_x", "r_y", "r_z")
    if v.shape[1] >= 6 and np.isfinite(v[:, :6]).any():
        for c in range(6):
            ax0.plot(t, v[:, c], lw=1.0, ls="-" if c < 3 else "--", label=labels[c])
        ax0.legend(ncol=6, fontsize=7, loc="upper right")
    else:
        ax0.text(0.5, 0.5, "no pose uncertainty (model without the local branch)", ha="center", va="center",
                 transform=ax0.transAxes)
    ax0.set_ylabel("pose uncertainty")
    ax0.grid(True, alpha=0.3)
    ax1.plot(t, v[:, -1], color="tab:purple", lw=1.0)
    ax1.set_ylabel("mean flow U")
    ax1.set_xlabel("time [s]")
    ax1.grid(True, alpha=0.3)
    fig.suptitle(title or "per-frame uncertainty (pair ending at each frame)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi)


# -- pair visuals (Fig. 9 columns 2-6) -----------------------------------------------------------------


@dataclass
class PairVisuals:
    """What Fig. 9 shows for one pair (all numpy)."""

    image: np.ndarray
    """(H,W,3) uint8, the network input crop of the first image."""
    features: np.ndarray
    """(C,h,w) first-layer feature maps of the pose network."""
    feature_channels: tuple[int, ...]
    """The channels picked for display (highest spatial variance)."""
    pose_uncertainty: np.ndarray
    """(h',w') pose uncertainty map (mean of U^T, U^R channels; SEA-RAFT's U when the model has no +U)."""
    flow_uncertainty: np.ndarray
    """(H,W) SEA-RAFT's U."""
    flow: np.ndarray
    """(2,H,W) flow."""
    source: str
    """Where `pose_uncertainty` comes from: "U^T,U^R" or "flow U"."""


def pair_visuals(model, image0, image1, intrinsics, size: tuple[int, int] = (448, 640), layer: str = "firstconv",
                 channels: int = 3, device: str | torch.device = "cpu",
                 view: tuple[int, int] | None = None) -> PairVisuals:
    """Run one pair (original images + their intrinsics) and collect the Fig. 9 maps.

    `layer`: the pose-network module whose output is shown (`firstconv` = the first encoder stage, three
    3x3 convolutions; `firstconv.0` = its first convolution only). `view`: the crop window (default
    `paper_view(size)`, as the runner).
    """
    from cuvo.vo.frames import paper_view, prepare_frame

    view = paper_view(size) if view is None else view
    a, k = prepare_frame(image0, intrinsics, size, view)
    b, _ = prepare_frame(image1, intrinsics, size, view)
    modules = dict(model.pose_net.named_modules())
    if layer not in modules:
        raise UserError(f"pose network has no module {layer!r} (e.g. firstconv, firstconv.0)")
    captured = {}
    handle = modules[layer].register_forward_hook(lambda _m, _i, out: captured.__setitem__("x", out.detach()))
    model = model.to(device).eval()
    try:
        with torch.inference_mode():
            out = model(a[None].to(device), b[None].to(device), k[None].float().to(device))
    finally:
        handle.remove()
    features = captured["x"][0].float().cpu().numpy()
    variance = features.reshape(features.shape[0], -1).var(axis=1)
    picked = tuple(int(c) for c in np.argsort(-variance)[:channels])
    if out.uncertainty_T is not None and out.uncertainty_R is not None:
        u = torch.cat([out.uncertainty_T, out.uncertainty_R], dim=1)[0].float().mean(0).cpu().numpy()
        source = "U^T,U^R"
    else:
        u = out.uncertainty[0, 0].float().cpu().numpy()
        source = "flow U"
    return PairVisuals(
        image=np.clip(a.permute(1, 2, 0).numpy(), 0, 255).astype(np.uint8),
        features=features, feature_channels=picked, pose_uncertainty=u,
        flow_uncertainty=out.uncertainty[0, 0].float().cpu().numpy(), flow=out.flow[0].float().cpu().numpy(),
        source=source,
    )


def _log_map(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.log(np.maximum(x, 1e-6))


def plot_uncertainty_map(path, visuals: PairVisuals, title: str | None = None, dpi: int = 110) -> Path:
    """Image | SEA-RAFT's U (log) | pose uncertainty map (overlaid on the image), to a PNG."""
    import cv2

    plt = pyplot()
    H, W = visuals.image.shape[:2]
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.9))
    axes[0].imshow(visuals.image)
    axes[0].set_title("input (network crop)", fontsize=9)
    im1 = axes[1].imshow(_log_map(visuals.flow_uncertainty), cmap="magma")
    axes[1].set_title("flow uncertainty log U (Eq. 1)", fontsize=9)
    fig.colorbar(im1, ax=axes[1], fraction=0.035)
    pose_u = cv2.resize(visuals.pose_uncertainty.astype(np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
    axes[2].imshow(visuals.image)
    im2 = axes[2].imshow(_log_map(pose_u), cmap="jet", alpha=0.55)
    axes[2].set_title(f"pose uncertainty log({visuals.source}) over the image", fontsize=9)
    fig.colorbar(im2, ax=axes[2], fraction=0.035)
    for ax in axes:
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path, dpi)


@dataclass
class Fig9Row:
    """One row of `fig9`: a sequence's trajectories and one pair's visuals."""

    name: str
    estimates: dict
    ground_truth: object
    visuals: PairVisuals
    protocol: str = "sim3"


def fig9(path, rows: list[Fig9Row], dpi: int = 100) -> Path:
    """Fig. 9 layout: per row [trajectory | image | 3 first-layer feature maps | pose uncertainty map]."""
    import cv2

    if not rows:
        raise UserError("fig9: no rows")
    plt = pyplot()
    fig, axes = plt.subplots(len(rows), 6, figsize=(22, 3.3 * len(rows)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.1, 1.4, 1.4, 1.4, 1.4, 1.4]})
    for r, row in enumerate(rows):
        ax = axes[r, 0]
        draw_trajectories(ax, row.estimates, row.ground_truth, row.protocol, legend=True)
        ax.set_title(f"{row.name}: trajectory ({row.protocol})", fontsize=9)
        v = row.visuals
        axes[r, 1].imshow(v.image)
        axes[r, 1].set_title("image", fontsize=9)
        for j, channel in enumerate(v.feature_channels[:3]):
            axes[r, 2 + j].imshow(v.features[channel], cmap="viridis")
            axes[r, 2 + j].set_title(f"first-layer feature, channel {channel}", fontsize=9)
        H, W = v.image.shape[:2]
        pose_u = cv2.resize(v.pose_uncertainty.astype(np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
        axes[r, 5].imshow(v.image)
        axes[r, 5].imshow(_log_map(pose_u), cmap="jet", alpha=0.55)
        axes[r, 5].set_title(f"pose uncertainty log({v.source})", fontsize=9)
        for ax in axes[r, 1:]:
            ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, path, dpi)
