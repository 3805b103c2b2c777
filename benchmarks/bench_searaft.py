"""SEA-RAFT speed by precision and mode, against the machine's fp32 and bf16 matmul peaks measured in the
same run.

    .venv/bin/python benchmarks/bench_searaft.py --threads 2 --json-dir docs/benchmarks   # 448x640, batch 1 and 8
    .venv/bin/python benchmarks/bench_searaft.py --device cuda --batch-sizes 1 8
    .venv/bin/python benchmarks/bench_searaft.py --quick                                   # smoke test

For each batch size, one JSON (`searaft_<variant>_<device>_batch<B>.json` under `--json-dir`) with these
configurations, timed interleaved repeat by repeat (a shared machine's speed drifts; ratios are taken within
a repeat, then the median over repeats):

- `plain_fp32_pairwise`: the plain reference modules (`SEARAFT`, no engine), one pair per call: the
  stand-in for the official implementation (same FLOPs, about the same speed);
- `<precision>_pairwise`: the inference engine (`accelerate(model, precision)`), one pair per call;
- `<precision>_sequence`: the engine frame by frame (`encode_frame` each new frame, `pair_flow` with the
  previous frame's encoding), per new frame in steady state (one feature-encoder pass plus one pair's context
  encoder and refinement);
- with bf16, also `path[<name>]_sequence` for every bf16 path `cuvo profile --tune` chooses among
  (`cuvo.models.flow.accelerate.tune.candidates`: the engine with the context encoder in bf16, the plain modules
  under bf16 autocast). The last line gives the fastest bf16 sequence mode as a ratio to plain fp32 pairwise
  (issue target: <= 0.40 on an AVX-512-BF16 or AMX CPU).

`--precision` lists the engine precisions (fp32, bf16, auto); bf16 is timed only where the device has
native bf16 matrix units (`native_bf16`): elsewhere PyTorch's bf16 kernels are emulated and far slower than
fp32 (the measured bf16 matmul peak shows by how much), and the JSON says it was skipped. Every call upsamples
only the final flow (`intermediate=False`, what CUVO and the runner use). FLOPs: the official formulation's
per pair (counted on the `meta` device) and what each configuration executes (`cuvo.models.flop_count`);
GFLOP/s are executed FLOPs per second, as a fraction of the peak of the precision's matmul.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
from pathlib import Path

import torch

from cuvo.allocator import keep_freed_memory
from cuvo.models.flop_count import flop_counter
from cuvo.models.flow import SEARAFT, encode_frame, pair_flow
from cuvo.models.flow.accelerate import accelerate, native_bf16, resolve_precision
from cuvo.report.peak import measure_matmul_peak_gflops
from cuvo.report.timing import time_once


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    parser.add_argument("--variant", default="S", choices=["S", "M"])
    parser.add_argument("--height", type=int, default=448)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--iters", type=int, default=4)
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--precision", nargs="+", choices=["fp32", "bf16", "auto"], default=["fp32", "bf16"],
                        help="engine precisions to time (default fp32 bf16)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="CPU intra-op threads (default: torch's)")
    parser.add_argument("--quick", action="store_true", help="smoke test: 128x160, 1 repeat")
    parser.add_argument("--json-dir", type=Path, default=None, help="write one JSON per batch size here")
    return parser.parse_args(argv)


def counted_flops(fn) -> int:
    counter = flop_counter(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def official_flops(variant: str, batch: int, height: int, width: int, iters: int) -> int:
    """FLOPs of one call of the official formulation: the plain modules on the `meta` device."""
    with torch.device("meta"):
        model = SEARAFT(variant).eval()
        image = torch.zeros(batch, 3, height, width)
    with torch.no_grad():
        return counted_flops(lambda: model(image, image, iters=iters, intermediate=False))


def bench_batch(args, device, batch: int, precisions: list[str], skipped: dict) -> dict:
    generator = torch.Generator().manual_seed(batch)
    frames = [(torch.rand(batch, 3, args.height, args.width, generator=generator) * 255).to(device) for _ in range(2)]
    model = SEARAFT(args.variant).eval().to(device)
    networks = {"plain_fp32": model, **{p: accelerate(model, p, enabled=True) for p in precisions}}

    def pairwise(net):
        return lambda: net(frames[0], frames[1], iters=args.iters, intermediate=False)

    def sequence(net):
        state = {"previous": encode_frame(net, frames[0], args.iters), "next": 1}

        def push():  # steady state: each push encodes one new frame and estimates one pair
            frame = encode_frame(net, frames[state["next"]], args.iters)
            pair_flow(net, state["previous"], frame, args.iters, intermediate=False)
            state["previous"], state["next"] = frame, state["next"] ^ 1
        return push

    runs = {"plain_fp32_pairwise": pairwise(model)}
    for p in precisions:
        runs[f"{p}_pairwise"] = pairwise(networks[p])
        runs[f"{p}_sequence"] = sequence(networks[p])
    if "bf16" in precisions:
        from cuvo.models.flow.accelerate.tune import candidates

        for path in candidates("bf16"):
            if path.precision == "bf16" and path.name != "engine bf16, context fp32":  # that one is bf16_sequence
                runs[f"path[{path.name}]_sequence"] = sequence(path.engine(model))
    peak_dtypes = {"fp32": torch.float32, "bf16": torch.bfloat16}
    with torch.inference_mode():
        flops = {name: counted_flops(run) for name, run in runs.items()}  # also the warm-up
        times = {name: [] for name in runs}
        peaks = {name: [] for name in peak_dtypes}
        for _ in range(args.repeats):
            for name, dtype in peak_dtypes.items():
                sizes = (1024, 2048) if name == "fp32" or native_bf16(device) else (256,)
                peaks[name].append(measure_matmul_peak_gflops(dtype, sizes=sizes, repeats=2, device=device))
            for name, run in runs.items():
                times[name].append(time_once(run, device))
    peak = {name: max(values) for name, values in peaks.items()}
    configurations = {}
    for name, values in times.items():
        precision = "fp32" if name.startswith("plain") else "bf16" if name.startswith("path[") else name.split("_")[0]
        seconds = min(values) / batch
        configurations[name] = {
            "seconds_per_frame_or_pair": seconds, "seconds_all": [v / batch for v in values],
            "executed_gflops_per_call": flops[name] / 1e9, "executed_gflops_per_s": flops[name] / min(values) / 1e9,
            "fraction_of_matmul_peak": flops[name] / min(values) / 1e9 / peak[precision],
            "vs_plain_fp32_pairwise_median": statistics.median(
                v / p for v, p in zip(values, times["plain_fp32_pairwise"])),
        }
    return {
        "device": str(device), "device_name": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(), "torch": torch.__version__, "variant": args.variant,
        "size": [args.height, args.width], "iters": args.iters, "batch": batch, "repeats": args.repeats,
        "official_gflops_per_pair": official_flops(args.variant, 1, args.height, args.width, args.iters) / 1e9,
        "matmul_peak_gflops": peak, "matmul_peak_gflops_all": peaks,
        "native_bf16": native_bf16(device), "skipped": skipped, "configurations": configurations,
    }


def fastest_admissible_bf16(args, device, configurations: dict) -> dict:
    """The fastest bf16 sequence-mode path that `cuvo profile --tune` would admit at this size (the bundled
    SEA-RAFT-S's flow on the tuner's probe pair within the budget: random weights say nothing about accuracy),
    by this run's timings."""
    from cuvo.models.flow.accelerate.tune import measure
    from cuvo.weights.checkpoint import load_cuvo

    names = {"engine bf16, context fp32": "bf16_sequence"}
    bundled = load_cuvo("cuvo_synthetic").to(device)
    ratios = {}
    for m in measure(bundled.flow_net, "bf16", (args.height, args.width), args.iters, lambda path, step: 0.0):
        key = names.get(m.path.name, f"path[{m.path.name}]_sequence")
        if m.path.precision == "bf16" and m.admissible and key in configurations:
            ratios[m.path.name] = configurations[key]["vs_plain_fp32_pairwise_median"]
    best = min(ratios, key=ratios.get)
    return {"configuration": best, "vs_plain_fp32_pairwise": ratios[best], "admissible": sorted(ratios)}


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.quick:
        args.height, args.width, args.repeats = 128, 160, 1
    device = torch.device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    keep_freed_memory()
    precisions, skipped = [], {}
    for requested in args.precision:
        precision = resolve_precision(requested, device)
        if precision == "bf16" and not native_bf16(device):
            skipped["bf16"] = "no native bf16 matrix units on this device (PyTorch's bf16 kernels are emulated)"
        elif precision not in precisions:
            precisions.append(precision)
    for batch in args.batch_sizes:
        result = bench_batch(args, device, batch, precisions, skipped)
        print(f"batch {batch}, {args.height}x{args.width}, {result['threads']} threads, official "
              f"{result['official_gflops_per_pair']:.1f} GFLOP/pair; matmul peak fp32 "
              f"{result['matmul_peak_gflops']['fp32']:.1f}, bf16 {result['matmul_peak_gflops']['bf16']:.2f} GFLOP/s")
        for name, row in result["configurations"].items():
            print(f"  {name:22s} {1e3 * row['seconds_per_frame_or_pair']:9.1f} ms  "
                  f"{row['executed_gflops_per_s']:7.1f} GFLOP/s ({100 * row['fraction_of_matmul_peak']:5.1f} % of peak)  "
                  f"x{row['vs_plain_fp32_pairwise_median']:.3f} of plain fp32 pairwise")
        for name, why in skipped.items():
            print(f"  {name}: skipped, {why}")
        if "bf16" in precisions:
            best = fastest_admissible_bf16(args, device, result["configurations"])
            result["best_bf16_sequence"] = best
            print(f"  fastest bf16 sequence mode within the accuracy budget: {best['configuration']}, "
                  f"x{best['vs_plain_fp32_pairwise']:.3f} of plain fp32 pairwise (target <= 0.40); "
                  f"admissible: {', '.join(best['admissible'])}")
        if args.json_dir:
            args.json_dir.mkdir(parents=True, exist_ok=True)
            path = args.json_dir / f"searaft_{args.variant}_{device.type}_batch{batch}.json"
            path.write_text(json.dumps(result, indent=1) + "\n")
            print(f"json -> {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
