"""Winograd F(4x4, 3x3) against oneDNN's direct kernel, per 3x3 convolution shape of SEA-RAFT at 448x640.

    .venv/bin/python benchmarks/bench_winograd.py --threads 2 --json docs/benchmarks/winograd_2threads.json

For every shape (input channels, output channels, 1/4 or 1/8 resolution; `--shapes all` adds the ones the
path leaves to the direct kernel) the two are timed alternately, call by call, with a ReLU as SEA-RAFT runs
them; reported: the best time of each and the median of the per-call ratios (the steadier figure on a
shared machine), and whether `winograd_applies` picks Winograd for the shape. Use it to check the
thresholds (`MIN_CHANNELS`, `CHUNK_TILES` in `cuvo.models.flow.accelerate.winograd`) on another CPU.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import torch

from cuvo.models.flow.accelerate.winograd import conv3x3_winograd, transform_weight, winograd_applies
from cuvo.report.timing import time_once

# (in, out, height, width, calls per pair) of SEA-RAFT-S's stride-1 3x3 convolutions at 448x640
APPLIED = [
    (256, 256, 56, 80, 10),   # encoders' layer3 (3 passes x 3) and init_conv
    (128, 128, 112, 160, 9),  # encoders' layer2
    (128, 256, 56, 80, 5),    # flow head's first layer (5 with final outputs), upsampling head
    (256, 192, 56, 80, 4),    # motion encoder convc2
    (256, 128, 56, 80, 4),    # motion encoder conv (padded to 128 outputs)
]
LEFT_DIRECT = [
    (64, 64, 224, 320, 12),   # encoders' layer1
    (128, 64, 56, 80, 4),     # motion encoder convf2
]


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None, help="CPU intra-op threads (default: torch's)")
    parser.add_argument("--repeats", type=int, default=12)
    parser.add_argument("--batch", type=int, default=1, help="images per call")
    parser.add_argument("--shapes", choices=["applied", "all"], default="all")
    parser.add_argument("--json", type=Path, default=None)
    return parser.parse_args(argv)


def compare(in_channels, out_channels, height, width, repeats, batch=1) -> dict:
    generator = torch.Generator().manual_seed(0)
    x = torch.randn(batch, in_channels, height, width, generator=generator).contiguous(memory_format=torch.channels_last)
    weight = torch.randn(out_channels, in_channels, 3, 3, generator=generator) / (9 * in_channels) ** 0.5
    bias = torch.randn(out_channels, generator=generator)
    weight_cl = weight.contiguous(memory_format=torch.channels_last)
    transformed = transform_weight(weight)

    def direct():
        return torch.ops.mkldnn._convolution_pointwise(x, weight_cl, bias, [1, 1], [1, 1], [1, 1], 1, "relu", [], "")

    def winograd():
        return conv3x3_winograd(x, transformed, bias, "relu")

    direct_times, winograd_times = [], []
    direct(), winograd()  # warm-up
    for _ in range(repeats):
        for run, times in ((direct, direct_times), (winograd, winograd_times)):
            times.append(time_once(run))
    flops = 2 * batch * height * width * in_channels * 9 * out_channels
    return {
        "shape": [in_channels, out_channels, height, width],
        "batch": batch,
        "applied": winograd_applies(x, weight, [1, 1], [1, 1], [1, 1], 1),
        "direct_ms": 1e3 * min(direct_times),
        "winograd_ms": 1e3 * min(winograd_times),
        "direct_gflops": flops / min(direct_times) / 1e9,
        "speedup_median": statistics.median(d / w for d, w in zip(direct_times, winograd_times)),
    }


def main(argv=None) -> list[dict]:
    args = parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    shapes = APPLIED + (LEFT_DIRECT if args.shapes == "all" else [])
    results = []
    print(f"{torch.get_num_threads()} threads, batch {args.batch}, torch {torch.__version__}")
    with torch.inference_mode():
        for in_channels, out_channels, height, width, calls in shapes:
            row = compare(in_channels, out_channels, height, width, args.repeats, args.batch) | {"calls_per_pair": calls}
            results.append(row)
            print(f"  {in_channels:3d} -> {out_channels:3d} at {height}x{width} (x{calls} per pair): direct "
                  f"{row['direct_ms']:6.2f} ms ({row['direct_gflops']:.0f} GFLOP/s), Winograd {row['winograd_ms']:6.2f} ms, "
                  f"speed-up {row['speedup_median']:.2f}x (median per call){'' if row['applied'] else '  [left direct]'}")
    if args.json is not None:
        args.json.write_text(json.dumps({"threads": torch.get_num_threads(), "batch": args.batch, "torch": torch.__version__,
                                         "results": results}, indent=2))
    return results


if __name__ == "__main__":
    main()
