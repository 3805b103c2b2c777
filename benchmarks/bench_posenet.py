"""Pose-network speed: latency per variant at 112x160, FLOPs vs the paper, training-step time and peak memory.

    .venv/bin/python benchmarks/bench_posenet.py                 # everything, CPU
    .venv/bin/python benchmarks/bench_posenet.py --quick         # latency + stage-1 step only
    .venv/bin/python benchmarks/bench_posenet.py --device cuda --json out.json

Measured:
- inference latency of the pose network alone (batch 1, 112x160, eval, `torch.inference_mode`), per variant,
  median of `--runs` after warm-up; FLOPs/MACs from `cuvo.models.summary` next to the paper's 1.59 G (MACs);
- a stage-1 training step of the `full` pose network (batch 8 at 112x160: forward, L1 loss, backward, AdamW);
- a stage-2 training step of the full CUVO model (batch 8 at 448x640: frozen SEA-RAFT-S with 4 iterations,
  pose network forward/backward, AdamW on the pose network).
Each training step runs in a fresh subprocess; its peak memory is the growth of the process's peak RSS
over the RSS after building the model and the batch (CPU), or `torch.cuda.max_memory_allocated` (GPU).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys

import torch

from cuvo.report.timing import time_calls


def _rss_bytes() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def pose_inputs(batch: int, device: str, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    flow = torch.randn(batch, 2, 112, 160, generator=gen) * 0.5
    k = torch.randn(batch, 2, 112, 160, generator=gen) * 0.5
    context = torch.randn(batch, 128, 56, 80, generator=gen)
    unc = 1 + torch.rand(batch, 1, 112, 160, generator=gen)
    return [t.to(device) for t in (flow, k, context, unc)]


def latency(variant: str, device: str, runs: int, warmup: int = 5) -> dict:
    from cuvo.models.pose import PoseNet, PoseNetConfig

    net = PoseNet(PoseNetConfig.for_variant(variant)).to(device).eval()
    args = pose_inputs(1, device)
    with torch.inference_mode():
        times = time_calls(lambda: net(*args), device, warmup, runs)
    return {"variant": variant, "median_ms": 1e3 * statistics.median(times), "min_ms": 1e3 * min(times),
            "runs": runs}


def _worker(kind: str, device: str, steps: int, batch: int) -> dict:
    """One training-step measurement (run in its own process so the peak memory is its own)."""
    from cuvo.models import CUVO, CUVOConfig, PoseNet, PoseNetConfig

    torch.manual_seed(0)
    if kind == "stage1":
        model = PoseNet(PoseNetConfig.for_variant("full")).to(device).train()
        flow, k, _, _ = pose_inputs(batch, device)
        params = list(model.parameters())

        def forward():
            return model(flow, k).pose
    else:
        model = CUVO(CUVOConfig(variant="full", flow_iters=4)).to(device).train()
        gen = torch.Generator().manual_seed(0)
        image0 = (torch.rand(batch, 3, 448, 640, generator=gen) * 255).to(device)
        image1 = torch.roll(image0, shifts=(2, 3), dims=(2, 3))
        K = torch.tensor([[320.0, 320.0, 319.5, 223.5]]).repeat(batch, 1).to(device)
        params = list(model.trainable_parameters())

        def forward():
            return model(image0, image1, K).pose
    target = torch.zeros(batch, 6, device=device)
    optimizer = torch.optim.AdamW(params, lr=1e-4)

    def step():
        optimizer.zero_grad(set_to_none=True)
        loss = (forward() - target).abs().mean()
        loss.backward()
        optimizer.step()

    rss_before = _rss_bytes()
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    times = time_calls(step, device, warmup=1, repeats=steps)  # the first step (allocations, optimizer state) untimed
    if device.startswith("cuda"):
        peak = torch.cuda.max_memory_allocated()
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - rss_before
    return {"kind": kind, "batch": batch, "steps": steps, "median_s": statistics.median(times),
            "peak_memory_mib": peak / 2**20, "device": device, "threads": torch.get_num_threads()}


def training_step(kind: str, device: str, steps: int, batch: int = 8) -> dict:
    cmd = [sys.executable, __file__, "--worker", kind, "--device", device, "--steps", str(steps), "--batch", str(batch)]
    result = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--runs", type=int, default=20, help="timed inference runs per variant")
    parser.add_argument("--steps", type=int, default=3, help="timed training steps")
    parser.add_argument("--batch", type=int, default=8, help="training batch")
    parser.add_argument("--quick", action="store_true", help="skip the stage-2 (full CUVO) training step")
    parser.add_argument("--json", help="also write the results to this JSON file")
    parser.add_argument("--worker", choices=["stage1", "stage2"], help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(args.worker, args.device, args.steps, args.batch)))
        return 0

    from cuvo.models.summary import PAPER, model_summary

    results = {"device": args.device, "threads": torch.get_num_threads(), "torch": torch.__version__,
               "latency": [], "training": []}
    print(f"device {args.device}, {torch.get_num_threads()} threads, torch {torch.__version__}")
    print(f"{'variant':<12}{'latency ms':>12}{'min ms':>9}{'GMAC':>8}{'GFLOP':>8}")
    for variant in ("baseline", "context", "uncertainty", "full"):
        row = latency(variant, args.device, args.runs)
        summary = model_summary(variant, include_flow=False)
        row.update(pose_macs=summary["pose_macs"], pose_flops=summary["pose_flops"])
        results["latency"].append(row)
        print(f"{variant:<12}{row['median_ms']:>12.1f}{row['min_ms']:>9.1f}{row['pose_macs'] / 1e9:>8.3f}"
              f"{row['pose_flops'] / 1e9:>8.3f}")
    print(f"{'paper full':<12}{'':>12}{'':>9}{PAPER['pose_flops'] / 1e9:>8.2f}")
    kinds = ["stage1"] if args.quick else ["stage1", "stage2"]
    for kind in kinds:
        row = training_step(kind, args.device, args.steps, args.batch)
        results["training"].append(row)
        what = "pose net 112x160" if kind == "stage1" else "CUVO 448x640, SEA-RAFT-S x4 frozen"
        print(f"{kind} training step, full, batch {row['batch']} ({what}): {row['median_s']:.2f} s, "
              f"peak memory +{row['peak_memory_mib']:.0f} MiB")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
