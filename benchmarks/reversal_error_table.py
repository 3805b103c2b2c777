"""Measure the paper's temporal-reversal approximation against the exact reversal on realistic motions.

The paper reverses a pair by negating the pose 6-vector (`T_1 = -I_6`: motion `[Rᵀ, -t]`) and the flow in
place (`M_1 = -I_2`). The exact reversal is `T⁻¹ = [Rᵀ, -Rᵀ t]` with the backward flow on frame 1's grid
(here from depth of frame 1, which the exact mode uses and which the tests prove equal to the rendered
reversed pair). On the synthetic generator's `handheld` and `driving` motions this script reports, per style:

- translation-direction error (deg): angle between the paper's and the exact reversed translation;
- translation error relative to |t| (%), rotation error (deg; zero by construction: log Rᵀ = -log R);
- flow end-point error (px) of the paper's flow `-F(x)` against the exact backward flow, on pixels valid in
  both, and relative to the mean flow magnitude;
- the part of that EPE caused by the paper's motion alone: rigid flow of (depth 1, paper motion) against
  rigid flow of (depth 1, exact motion).

    .venv/bin/python benchmarks/reversal_error_table.py [--size 640x480] [--seeds 3] [--pairs 12] [--json out]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import torch

from cuvo.augment import ReversalParams, apply_reversal
from cuvo.augment.functional import reverse_motion
from cuvo.synthetic.world import SynthConfig, build_world, render_pair
from cuvo.geometry import in_view, rigid_flow, so3_log


def pair_errors(sample) -> dict:
    T = sample.T_c0_c1[None]
    exact = apply_reversal(sample, ReversalParams("exact", backward_flow="depth"))
    paper = apply_reversal(sample, ReversalParams("paper"))
    te, tp = exact.T_c0_c1[:3, 3], paper.T_c0_c1[:3, 3]
    t_norm = float(te.norm())
    cos = float(torch.dot(te, tp) / (te.norm() * tp.norm()).clamp_min(1e-300))
    direction = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    rot_err = math.degrees(float(so3_log((paper.T_c0_c1[:3, :3].T @ exact.T_c0_c1[:3, :3])[None]).norm()))
    both = exact.valid & paper.valid
    epe = (paper.flow - exact.flow).norm(dim=0)[both]
    mag = exact.flow.norm(dim=0)[both]
    depth1 = sample.depth1[None].double()
    K = sample.intrinsics[None]
    f_exact, ok_e = rigid_flow(depth1, reverse_motion(T, "exact"), K)
    f_paper, ok_p = rigid_flow(depth1, reverse_motion(T, "paper"), K)
    m = (ok_e & ok_p & in_view(f_exact) & exact.valid[None])[0]
    motion_epe = (f_paper - f_exact)[0].norm(dim=0)[m]
    return {
        "t_norm_m": t_norm,
        "rotation_deg": math.degrees(float(so3_log(T[:, :3, :3]).norm())),
        "direction_deg": direction,
        "translation_rel": float((tp - te).norm()) / max(t_norm, 1e-12),
        "rotation_err_deg": rot_err,
        "epe_px": float(epe.mean()),
        "epe_rel": float(epe.mean() / mag.mean().clamp_min(1e-12)),
        "flow_px": float(mag.mean()),
        "motion_epe_px": float(motion_epe.mean()),
        "valid": float(both.float().mean()),
    }


def summarise(rows: list[dict]) -> dict:
    out = {}
    for key in rows[0]:
        values = np.array([r[key] for r in rows])
        out[key] = {"mean": float(values.mean()), "median": float(np.median(values)),
                    "p95": float(np.percentile(values, 95)), "max": float(values.max())}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="640x480", help="WxH of the rendered images (default TartanAir's 640x480)")
    parser.add_argument("--seeds", type=int, default=3, help="sequences per style")
    parser.add_argument("--frames", type=int, default=120, help="frames of each generated camera path")
    parser.add_argument("--pairs", type=int, default=12, help="consecutive-frame pairs taken from each path")
    parser.add_argument("--styles", default="handheld,driving")
    parser.add_argument("--json", default=None, help="write the per-pair rows and summaries here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    width, height = (int(v) for v in args.size.lower().split("x"))
    results = {}
    start = time.time()
    for style in args.styles.split(","):
        rows = []
        for seed in range(args.seeds):
            # pairs (i, i+1) spread evenly over a long path, so turns and straight stretches are both sampled
            world = build_world(SynthConfig(frames=args.frames, seed=seed, style=style, width=width, height=height))
            for i in np.linspace(0, args.frames - 2, args.pairs).round().astype(int):
                sample = render_pair(world, world.T_w_c[i], world.T_w_c[i + 1], world.intrinsics, (height, width))
                rows.append(pair_errors(sample))
        results[style] = {"rows": rows, "summary": summarise(rows)}
    elapsed = time.time() - start

    print(f"Paper reversal (-I_6 on the pose, -F in place) vs exact (T^-1, backward flow from depth 1); "
          f"synthetic {width}x{height}, fx = {320 * width / 640:g}, 10 fps, {args.seeds} paths x "
          f"{args.pairs} pairs per style ({elapsed:.0f} s)\n")
    header = ("| style | pairs | translation per frame (m) | rotation per frame (deg) | translation direction error (deg) "
              "| translation error (% of ‖t‖) | rotation error (deg) | flow EPE (px) | EPE / mean flow | "
              "EPE from the motion alone (px) |")
    print(header)
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for style, res in results.items():
        s = res["summary"]

        def cell(key, scale=1.0, fmt="{:.2f}"):
            return f"{fmt.format(s[key]['mean'] * scale)} / {fmt.format(s[key]['p95'] * scale)}"

        print(f"| {style} | {len(res['rows'])} | {cell('t_norm_m', fmt='{:.3f}')} | {cell('rotation_deg')} | "
              f"{cell('direction_deg')} | {cell('translation_rel', 100, '{:.1f}')} | "
              f"{s['rotation_err_deg']['max']:.1e} (max) | {cell('epe_px')} | {cell('epe_rel', 100, '{:.0f}%')} | "
              f"{cell('motion_epe_px')} |")
    print("\ncells: mean / 95th percentile over pairs")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"size": [width, height], "results": results}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
