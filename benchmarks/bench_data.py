"""Data-loading speed: TartanAir-layout pairs with flow, preprocessed to the network input, through a DataLoader.

Writes a TartanAir-layout trajectory (640x480 PNG images with natural-image statistics, (480,640,2) float32
flow .npy, uint8 mask .npy, float32 depth .npy — the sizes of the real dataset) to a temporary folder, then
times `TartanAirPairs(..., transform=ToNetwork())` through `make_loader` (batch 8, 2 workers by default):

- stage 2 inputs: images + flow + mask, centre crop to 448x640 and the 1/4 intrinsics layer;
- the same through the decoded-image cache (second epoch);
- stage 1 inputs: flow + mask only;
- images + flow with TartanVO's random resize-crop instead of the centre crop.

    .venv/bin/python benchmarks/bench_data.py [--pairs 200] [--workers 2] [--batch 8] [--out results.json]

The issue's target: >= 50 pairs/s with 2 workers for the first line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from cuvo.data.images import DecodedCache
from cuvo.data.loading import make_loader
from cuvo.data.preprocess import RandomResizeCrop, ToNetwork
from cuvo.data.tartanair import TartanAirPairs


def write_tree(root: Path, frames: int, seed: int = 0) -> Path:
    """One ENV/Easy/P000 trajectory with `frames` frames at TartanAir's sizes."""
    rng = np.random.default_rng(seed)
    traj = root / "bench" / "Easy" / "P000"
    for sub in ("image_left", "depth_left", "flow"):
        (traj / sub).mkdir(parents=True, exist_ok=True)
    # a large textured canvas (multi-scale noise: PNGs compress and decode like real frames); frames are crops
    canvas = np.zeros((480 + 4 * frames, 640 + 4 * frames, 3), np.float32)
    for scale in (4, 16, 64):
        small = rng.normal(size=(canvas.shape[0] // scale + 2, canvas.shape[1] // scale + 2, 3)).astype(np.float32)
        canvas += cv2.resize(small, (canvas.shape[1], canvas.shape[0]), interpolation=cv2.INTER_CUBIC) * (40 / np.sqrt(scale / 4))
    canvas = np.clip(canvas + 128, 0, 255).astype(np.uint8)
    flow = np.full((480, 640, 2), -4.0, np.float32)
    mask = np.zeros((480, 640), np.uint8)
    mask[:, :4] = 100
    for i in range(frames):
        cv2.imwrite(str(traj / "image_left" / f"{i:06d}_left.png"), canvas[4 * i:4 * i + 480, 4 * i:4 * i + 640])
        np.save(traj / "depth_left" / f"{i:06d}_left_depth.npy", rng.uniform(1, 50, (480, 640)).astype(np.float32))
        if i + 1 < frames:
            np.save(traj / "flow" / f"{i:06d}_{i + 1:06d}_flow.npy", flow)
            np.save(traj / "flow" / f"{i:06d}_{i + 1:06d}_mask.npy", mask)
    (traj / "pose_left.txt").write_text("".join(f"{0.1 * i} 0 0 0 0 0 1\n" for i in range(frames)))
    return root


def _cpu(who) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def measure(dataset, workers: int, batch: int, epochs: int = 1) -> dict:
    """Wall-clock pairs/s, and the CPU seconds the workers (finished child processes) and the main process
    spent: `cpu_limited_pairs_per_s` = the rate if the workers had their cores to themselves (on cores
    shared with other jobs the wall-clock rate depends on the load at the time)."""
    pairs = 0
    start, child0, self0 = time.perf_counter(), _cpu(resource.RUSAGE_CHILDREN), _cpu(resource.RUSAGE_SELF)
    for epoch in range(epochs):
        loader = make_loader(dataset, batch, seed=0, epoch=epoch, num_workers=workers, pin_memory=False)
        for b in loader:
            pairs += b.T_c0_c1.shape[0]
        del loader  # workers exit: their CPU time is now counted in RUSAGE_CHILDREN
    total = time.perf_counter() - start
    child = _cpu(resource.RUSAGE_CHILDREN) - child0
    main_cpu = _cpu(resource.RUSAGE_SELF) - self0
    per_pair_ms = 1000 * child / pairs
    limit = pairs / max(child / max(workers, 1), main_cpu, 1e-9)
    return {"pairs": pairs, "seconds": round(total, 3), "pairs_per_s": round(pairs / total, 1),
            "worker_cpu_ms_per_pair": round(per_pair_ms, 2), "main_cpu_ms_per_pair": round(1000 * main_cpu / pairs, 2),
            "cpu_limited_pairs_per_s": round(limit, 1), "load_average": round(os.getloadavg()[0], 2)}


def _print(name: str, r: dict) -> None:
    print(f"{name:48s} {r['pairs_per_s']:6.1f} pairs/s wall (load {r['load_average']}), worker CPU "
          f"{r['worker_cpu_ms_per_pair']:5.1f} ms/pair -> {r['cpu_limited_pairs_per_s']:6.1f} pairs/s on free cores",
          flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--out", help="write the results as JSON here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results = {"machine": {"cpus": os.cpu_count(), "torch": torch.__version__, "opencv": cv2.__version__},
               "workers": args.workers, "batch": args.batch}
    with tempfile.TemporaryDirectory() as tmp:
        root = write_tree(Path(tmp) / "tartanair", args.pairs + 1)
        net = ToNetwork()
        cases = {
            "images+flow, center crop 448x640 + K^c": TartanAirPairs(root, load=("image", "flow"), transform=net),
            "flow only (stage 1), center crop + K^c": TartanAirPairs(root, load=("flow",), transform=net),
            "images+flow, random resize-crop + K^c": TartanAirPairs(root, load=("image", "flow"),
                                                                    transform=RandomResizeCrop()),
        }
        single = TartanAirPairs(root, load=("image", "flow"), transform=net)
        t = time.perf_counter()
        for k in range(min(40, len(single))):
            single[k]
        results["ms_per_pair_main_process"] = round(1000 * (time.perf_counter() - t) / min(40, len(single)), 2)
        for name, ds in cases.items():
            results[name] = measure(ds, args.workers, args.batch)
            _print(name, results[name])
        cached = TartanAirPairs(root, load=("image", "flow"), transform=net, cache=DecodedCache(Path(tmp) / "cache"))
        measure(cached, args.workers, args.batch)  # fills the cache
        name = "images+flow, center crop, decoded cache (warm)"
        results[name] = measure(cached, args.workers, args.batch)
        _print(name, results[name])
    print(f"single process: {results['ms_per_pair_main_process']} ms per pair (images+flow, center crop)")
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2))
    r = results["images+flow, center crop 448x640 + K^c"]
    print(f"target >= 50 pairs/s with 2 workers: wall clock {r['pairs_per_s']} (load average {r['load_average']} "
          f"on {os.cpu_count()} cores), {r['cpu_limited_pairs_per_s']} with the 2 cores free")
    return 0


if __name__ == "__main__":
    sys.exit(main())
