"""Figures of the analogy transforms for docs/augmentation.md: one per transform, each showing the image pair,
the flow and the motion before and after (`docs/figures/augment_{reversal,hmirror,vmirror,rotation}.png`).

    .venv/bin/python benchmarks/augment_figures.py [--out docs/figures] [--size 640x480]
"""

from __future__ import annotations

import argparse
import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from cuvo.augment import MirrorParams, ReversalParams, RotationParams, apply_mirror, apply_reversal, apply_rotation  # noqa: E402
from cuvo.synthetic.world import SynthConfig, build_world, render_pair  # noqa: E402
from cuvo.geometry import transform_to_pose6  # noqa: E402
from cuvo.models.pose.encoding import motion_to_encoding  # noqa: E402
from cuvo.flow_viz import flow_to_rgb  # noqa: E402


def motion_text(T: torch.Tensor) -> str:
    pose = transform_to_pose6(T[None])[0]
    enc = motion_to_encoding(T[None])[0]
    t = ", ".join(f"{v:+.3f}" for v in pose[:3].tolist())
    r = ", ".join(f"{math.degrees(v):+.2f}" for v in pose[3:].tolist())
    e = ", ".join(f"{v:+.2f}" for v in enc.tolist())
    return f"OpenCV  t = ({t}) m\n        r = ({r})°\nNED enc = ({e})"


def show(sample, axes, label, max_flow):
    for ax, img, name in ((axes[0], sample.image0, "image 0"), (axes[1], sample.image1, "image 1")):
        ax.imshow(img.permute(1, 2, 0).clamp(0, 255).numpy().astype(np.uint8))
        ax.set_title(f"{label}: {name}", fontsize=9)
    axes[2].imshow(flow_to_rgb(sample.flow, max_flow=max_flow, valid=sample.valid))
    axes[2].set_title(f"{label}: flow 0→1 (black = invalid)", fontsize=9)
    axes[3].text(0.0, 0.5, f"{label}: motion T_c0_c1\n\n" + motion_text(sample.T_c0_c1), family="monospace",
                 fontsize=8, va="center")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    axes[3].axis("off")


def figure(rows, title, path):
    fig, axes = plt.subplots(len(rows), 4, figsize=(17, 3.3 * len(rows)),
                             gridspec_kw={"width_ratios": [1, 1, 1, 0.95]})
    axes = np.atleast_2d(axes)
    max_flow = max(float(s.flow[:, s.valid].norm(dim=0).quantile(0.99)) for s, _ in rows)
    for (sample, label), ax in zip(rows, axes):
        show(sample, ax, label, max_flow)
    fig.suptitle(textwrap.fill(title, 150), fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    print("wrote", path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/figures")
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    W, H = (int(v) for v in args.size.lower().split("x"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = build_world(SynthConfig(frames=8, seed=5, style="handheld", width=W, height=H))
    T = world.T_w_c
    sample = render_pair(world, T[4], T[6], world.intrinsics, (H, W))  # two frames apart: visible motion

    exact = apply_reversal(sample, ReversalParams("exact"))
    paper = apply_reversal(sample, ReversalParams("paper"))
    figure([(sample, "original"), (exact, "exact reversal"), (paper, "paper reversal")],
           "Temporal reversal: frames swapped; exact: motion T⁻¹ and the backward flow on frame 1's grid; "
           "paper: 6-vector and flow negated in place (T_1 = -I_6, M_1 = -I_2)", out / "augment_reversal.png")
    figure([(sample, "original"), (apply_mirror(sample, MirrorParams("horizontal")), "horizontal mirror")],
           "Horizontal mirror: images and flow flipped left-right, u negated, cx' = W-1-cx; motion M T M with "
           "M = diag(-1,1,1): t_x, r_y, r_z change sign (NED encoding: T_3 = diag(1,-1,1,-1,1,-1))",
           out / "augment_hmirror.png")
    figure([(sample, "original"), (apply_mirror(sample, MirrorParams("vertical")), "vertical mirror")],
           "Vertical mirror: flipped up-down, v negated, cy' = H-1-cy; motion M T M with M = diag(1,-1,1): "
           "t_y, r_x, r_z change sign (NED encoding: T_4 = diag(1,1,-1,-1,-1,1))", out / "augment_vmirror.png")
    rotated = apply_rotation(sample, RotationParams(math.radians(30)))
    figure([(sample, "original"), (rotated, "rotated 30°")],
           "Rotation by +30° (counter-clockwise as displayed) about the image centre, largest inscribed "
           "rectangle of the output aspect cropped and resized in one affine map; flow vectors rotated and "
           "scaled, motion conjugated by the roll Q (t -> Q t, r -> Q r)", out / "augment_rotation.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
