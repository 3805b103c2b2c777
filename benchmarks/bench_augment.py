"""Speed of the analogy transforms on one CPU core (torch.set_num_threads(1)).

Image pairs (stage 2; float32, and uint8 as decoded — what the stage-2 training loader carries, which the
transforms keep uint8 and resample with OpenCV) and flow-level samples (stage 1: flow, valid mask, depth of both frames)
at the network size 448x640, and the whole per-sample stage-2 loader path (views + `stage2_inputs`). The
target: the `full` strategy on image pairs at 200 pairs/s or more per core, so
augmentation never bounds training throughput.

Timing on a shared machine is noisy, so every case reports the best wall time over the repeats (closest to
an idle core), the median wall time and the median CPU time of the thread (time.thread_time: what the work
costs the core it runs on, less sensitive to other processes).

    .venv/bin/python benchmarks/bench_augment.py [--repeats 30] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import cv2
import torch

from cuvo.augment import (
    MirrorParams,
    ReversalParams,
    RotationParams,
    Strategy,
    apply_mirror,
    apply_reversal,
    apply_rotation,
)
from cuvo.data.sample import PairSample
from cuvo.geometry import pose6_to_transform, rigid_flow
from cuvo.train.inputs import stage2_inputs

SIZE = (448, 640)
TARGET = 200.0


def image_pair(seed: int = 0) -> PairSample:
    g = torch.Generator().manual_seed(seed)
    H, W = SIZE
    return PairSample(
        image0=255 * torch.rand(3, H, W, generator=g),
        image1=255 * torch.rand(3, H, W, generator=g),
        intrinsics=torch.tensor([320.0, 320.0, 319.5, 223.5], dtype=torch.float64),
        T_c0_c1=pose6_to_transform(torch.tensor([0.05, -0.02, 0.4, 0.01, 0.03, -0.005], dtype=torch.float64)),
        meta={"sequence": "bench"},
    )


def flow_sample(seed: int = 0) -> PairSample:
    """A stage-1 sample: rigid flow of a slanted plane with a box in front, its mask, depth of both frames."""
    s = image_pair(seed)
    H, W = SIZE
    v = torch.arange(H, dtype=torch.float64).view(H, 1).expand(H, W)
    depth = 4.0 + 20.0 * (1 - v / H)
    depth = depth.clone()
    depth[150:300, 200:420] = 3.0
    flow, ok = rigid_flow(depth[None], s.T_c0_c1[None], s.intrinsics[None])
    return s.replace(image0=None, image1=None, flow=flow[0].float(), valid=ok[0], depth0=depth.float(),
                     depth1=(depth * 0.98).float())


def measure(fn, repeats: int) -> dict:
    fn()  # warm-up
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.thread_time()
        fn()
        cpus.append(time.thread_time() - c)
        walls.append(time.perf_counter() - w)
    walls.sort()
    cpus.sort()
    best, median, cpu = walls[0], walls[len(walls) // 2], cpus[len(cpus) // 2]
    return {"best_ms": best * 1e3, "median_ms": median * 1e3, "cpu_ms": cpu * 1e3,
            "pairs_per_s_best": 1 / best, "pairs_per_s_cpu": 1 / cpu}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cv2.setNumThreads(1)  # the uint8 path resamples with OpenCV
    g = torch.Generator().manual_seed(0)
    pair, flows = image_pair(), flow_sample()
    full = Strategy("full")
    theta = lambda: 2 * math.pi * float(torch.rand(1, generator=g))  # noqa: E731
    pair8 = pair.replace(image0=pair.image0.to(torch.uint8), image1=pair.image1.to(torch.uint8))
    cases = {
        "images: reversal": lambda: apply_reversal(pair, ReversalParams("exact")),
        "images: horizontal mirror": lambda: apply_mirror(pair, MirrorParams("horizontal")),
        "images: vertical mirror": lambda: apply_mirror(pair, MirrorParams("vertical")),
        "images: rotation (random theta)": lambda: apply_rotation(pair, RotationParams(theta())),
        "images: full, views (3 augmented pairs)": lambda: full.views(pair, g),
        "images: full, chain (1 pair, all 3 applied)": lambda: full.chain(pair, g),
        "uint8 images: rotation (random theta)": lambda: apply_rotation(pair8, RotationParams(theta())),
        "uint8 images: full, views (3 augmented pairs)": lambda: full.views(pair8, g),
        "uint8 images: full, chain (1 pair, all 3 applied)": lambda: full.chain(pair8, g),
        "uint8 training loader: full views + stage2_inputs": lambda: [stage2_inputs(v) for v in full.views(pair8, g)],
        "float32 training loader: full views + stage2_inputs": lambda: [stage2_inputs(v) for v in full.views(pair, g)],
        "flow: reversal exact (depth 1)": lambda: apply_reversal(flows, ReversalParams("exact")),
        "flow: reversal exact (splat)": lambda: apply_reversal(flows.replace(depth1=None), ReversalParams("exact")),
        "flow: reversal paper": lambda: apply_reversal(flows, ReversalParams("paper")),
        "flow: horizontal mirror": lambda: apply_mirror(flows, MirrorParams("horizontal")),
        "flow: rotation (random theta)": lambda: apply_rotation(flows, RotationParams(theta())),
        "flow: full, views": lambda: full.views(flows, g),
    }
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"analogy augmentation at {SIZE[0]}x{SIZE[1]}, 1 thread, {args.repeats} repeats, "
          f"load average {load:.1f} on {os.cpu_count()} CPUs\n")
    print("| case | best (ms) | median (ms) | CPU (ms) | pairs/s (best) | pairs/s (CPU) |")
    print("|---|---:|---:|---:|---:|---:|")
    results = {}
    for name, fn in cases.items():
        r = measure(fn, args.repeats)
        results[name] = r
        print(f"| {name} | {r['best_ms']:.2f} | {r['median_ms']:.2f} | {r['cpu_ms']:.2f} | "
              f"{r['pairs_per_s_best']:.0f} | {r['pairs_per_s_cpu']:.0f} |", flush=True)
    for name in [n for n in results if "full" in n and not n.startswith("flow")]:
        rate = results[name]["pairs_per_s_best"]
        verdict = "meets" if rate >= TARGET else "MISSES"
        print(f"\n{name}: {rate:.0f} input pairs/s per core (best) — {verdict} the {TARGET:.0f} pairs/s target")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"size": SIZE, "load_average": load, "results": results}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
