"""Per-frame latency of the VO runner with a CUVO model at 448x640, its FLOPs and the fraction of the machine's
measured peak that this is.

    .venv/bin/python benchmarks/bench_runner.py                      # CPU, current thread count
    .venv/bin/python benchmarks/bench_runner.py --threads 1 --frames 8
    .venv/bin/python benchmarks/bench_runner.py --device cuda        # bf16 autocast, batch 1 and 8
    .venv/bin/python benchmarks/bench_runner.py --json out.json
    .venv/bin/python benchmarks/bench_runner.py --weights cuvo_synthetic   # the bundled model on 448x640 frames

Modes timed (random weights: the cost does not depend on them; random frames; `--weights` a bundled model
or checkpoint, which runs at its own network size):
- `pairwise`: `CUVO.forward` on each consecutive pair (no reuse: both feature encodings every pair);
- `streaming`: `VORunner.step` frame by frame (the previous frame's features reused);
- `sequence bN`: `VORunner.run` with N pairs per batch (features reused, pairs batched); per frame in steady
  state: from the first frame's output (its feature encoding only) to the last, over the N - 1 pairs. The
  whole run per pair, the first frame's encoding included, is in the JSON (`whole_run_ms_per_frame`).
Latency is per frame (= per pair) in steady state (the first frame / warm-up excluded). FLOPs per frame come
from `cuvo.models.summary` (flop_counter; 2 FLOPs per multiply-add): a full pair for `pairwise`, a pair
minus one feature encoding for the reuse modes. "% of peak" = achieved FLOP/s over the float32 matmul peak
measured by `cuvo.report.peak` (`python -m cuvo.report.peak`) with the same thread count (the bf16 peak with --precision bf16).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from cuvo.report.timing import time_once


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: torch's default)")
    p.add_argument("--frames", type=int, default=None, help="frames per mode (default 6 CPU, 50 CUDA)")
    p.add_argument("--size", default="448x640", help="frame size HxW (default 448x640)")
    p.add_argument("--weights", default="random",
                   help="random (the paper's model at the frame size, default) or a bundled name / checkpoint, "
                        "which runs at the size it was trained at (frames cropped and resized to it)")
    p.add_argument("--batches", default=None, help="sequence-mode batch sizes, e.g. 1,4 (default 4 CPU, 1,8 CUDA)")
    p.add_argument("--precision", choices=("fp32", "bf16", "auto"), default="auto",
                   help="networks' matrix work (auto: bf16 where the device has native bf16 matrix units)")
    p.add_argument("--no-peak", action="store_true", help="skip the matmul peak measurement")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--allocator", choices=["keep", "default"], default="keep",
                   help="keep: cuvo.allocator.keep_freed_memory(), as the cuvo command runs (default); default: glibc's")
    args = p.parse_args(argv)
    if args.allocator == "keep":
        from cuvo.allocator import keep_freed_memory

        keep_freed_memory()

    from cuvo.models.summary import model_summary
    from cuvo.vo.frames import paper_view, prepare_frame
    from cuvo.vo.runner import VORunner, resolve_device
    from cuvo.weights.checkpoint import load_cuvo

    device = resolve_device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    threads = torch.get_num_threads()
    cuda = device.type == "cuda"
    frames_n = args.frames or (50 if cuda else 6)
    batches = [int(b) for b in (args.batches or ("1,8" if cuda else "4")).split(",")]
    from cuvo.models.flow.accelerate import resolve_precision

    precision = resolve_precision(args.precision, device)
    amp = precision == "bf16"
    H, W = (int(v) for v in args.size.lower().split("x"))
    model = load_cuvo(args.weights)
    net = (H, W) if args.weights == "random" else tuple(model.config.image_size)
    summary = model_summary(model.config.variant, flow_variant=model.config.flow_variant, image_size=net,
                            flow_iters=model.config.flow_iters, pose_config=model.pose_net.config)
    pair_flops = summary["total_flops"]
    reuse_flops = pair_flops - summary["flow_feature_encoder_flops"]
    K = (0.8 * W, 0.8 * W, (W - 1) / 2, (H - 1) / 2)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (H, W, 3), dtype=np.uint8) for _ in range(frames_n + 1)]

    results = {"device": str(device), "threads": threads, "allocator": args.allocator, "size": [H, W], "network_size": list(net),
               "weights": args.weights, "precision": precision, "frames": frames_n,
               "variant": model.config.variant, "flow_iters": model.config.flow_iters,
               "pair_gflops": pair_flops / 1e9, "reuse_gflops": reuse_flops / 1e9, "modes": {},
               "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
               "torch": torch.__version__}
    if cuda:
        results["device_name"] = torch.cuda.get_device_name(device)
    else:
        from cuvo.report.profile import device_name

        results["device_name"] = device_name(device)

    model = model.to(device).eval()

    # pairwise: CUVO.forward per pair
    prepared = [prepare_frame(f, K, net, paper_view(net)) for f in frames]
    times = []
    with torch.inference_mode():
        for i in range(frames_n):
            a, k = prepared[i]
            b, _ = prepared[i + 1]
            a, b, k = a[None].to(device), b[None].to(device), k[None].float().to(device)
            times.append(time_once(lambda: model(a, b, k, precision=precision), device))
    results["modes"]["pairwise"] = _summary(times[1:] or times, pair_flops)

    # streaming
    runner = VORunner(model, K, size=net, device=device, precision=precision)
    times = [time_once(lambda: runner.step(f, float(i)), device) for i, f in enumerate(frames)]
    results["modes"]["streaming"] = _summary(times[2:] or times[1:], reuse_flops)

    # sequence mode
    for batch in batches:
        runner = VORunner(model, K, size=net, device=device, precision=precision, batch_size=batch)
        runner.run(frames[: batch + 1])  # warm-up at this batch size
        # steady state, as for streaming: from the first frame's output (its feature encoding alone, no pair)
        # to the last pose, over the N - 1 pairs; the whole run, first frame included, is kept beside it
        start = time.perf_counter()
        first_done = None
        for _ in runner.iter_run(frames):
            if first_done is None:
                first_done = time.perf_counter()
        end = time.perf_counter()
        pairs = len(frames) - 1
        results["modes"][f"sequence b{batch}"] = _summary([(end - first_done) / pairs], reuse_flops,
                                                          model_seconds=runner.model_seconds,
                                                          whole_run_ms_per_frame=1000 * (end - start) / pairs)

    if not args.no_peak:
        from cuvo.report.peak import measure_matmul_peak_gflops

        dtype = torch.bfloat16 if amp else torch.float32
        results["peak_gflops"] = measure_matmul_peak_gflops(dtype=dtype, device=device)
        results["peak_dtype"] = str(dtype)
        for mode in results["modes"].values():
            mode["fraction_of_peak"] = mode["gflops_per_s"] / results["peak_gflops"]

    print(f"bench_runner: CUVO ({args.weights}, {results['variant']}, SEA-RAFT-{model.config.flow_variant} "
          f"{results['flow_iters']} iters) on {H}x{W} frames, network {net[0]}x{net[1]}, on "
          f"{results['device_name']}, {threads} threads, {'bf16' if amp else 'fp32'}; load average "
          f"{results['load_average']}")
    print(f"FLOPs per frame: {pair_flops / 1e9:.1f} G pairwise, {reuse_flops / 1e9:.1f} G with feature reuse")
    print(f"{'mode':<14}{'ms/frame':>11}{'FPS':>8}{'GFLOP/s':>10}{'% of peak':>11}")
    for name, m in results["modes"].items():
        frac = m.get("fraction_of_peak")
        print(f"{name:<14}{m['ms_per_frame']:>11.1f}{m['fps']:>8.2f}{m['gflops_per_s']:>10.1f}"
              f"{'' if frac is None else f'{100 * frac:.1f}':>11}")
    if "peak_gflops" in results:
        print(f"machine peak ({results['peak_dtype']} matmul, {threads} threads): {results['peak_gflops']:.1f} GFLOP/s")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


def _summary(times, flops, **extra):
    latency = statistics.median(times)
    out = {"ms_per_frame": 1000 * latency, "fps": 1 / latency, "gflops_per_s": flops / latency / 1e9,
           "runs": len(times)}
    out.update(extra)
    return out


if __name__ == "__main__":
    sys.exit(main())
