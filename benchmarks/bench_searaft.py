"""SEA-RAFT speed: FLOPs per pair, time per pair against the machine's matmul peak, sequence mode, GPU FPS.

    .venv/bin/python benchmarks/bench_searaft.py                       # CPU, S, 448x640, 4 iterations
    .venv/bin/python benchmarks/bench_searaft.py --device cuda --batch-sizes 1 8 --amp bf16
    .venv/bin/python benchmarks/bench_searaft.py --quick               # small size, 1 repeat (smoke test)

Reported:
- FLOPs per pair from `torch.utils.flop_counter.FlopCounterMode` (`cuvo.models.flop_count`; convolutions,
  matmuls; 2 per MAC) of the official formulation (counted on the `meta` device: the plain modules), and
  the FLOPs the inference fast paths actually execute (fewer: Winograd's algorithm for the wide 3x3
  convolutions, the ConvNeXt `final` layer composed with pwconv2, see docs/searaft.md);
- time per pair (best of `--repeats`) and achieved GFLOP/s — the official formulation's FLOPs per second,
  as model-FLOP utilisation is usually stated, and the executed ones — as a fraction of
  `measure_matmul_peak_gflops` (measured between the runs; the highest value is used, so the fraction is a
  lower bound) and, because a shared machine's speed drifts, each repeat against the peaks measured just
  before and after it (`fraction_of_adjacent_peak`: the best repeat);
- sequence mode (`StreamingFlow`): time per new frame in steady state (one feature-encoder pass plus one
  pair's refinement) and time per produced flow over `--seq-frames` frames, each against the pairwise time;
  and the median over all pushes of each push against a pairwise call of the same pair timed just before
  it (`sequence_vs_adjacent_pairwise`: on a shared machine, whose speed drifts, the steadier figure);
- with `--breakdown`: the feature encoder, the context encoder and the rest timed inside the same pairwise
  calls, each against its FLOPs;
- with `--compare-direct`: each repeat's pair also timed with the 3x3 convolutions on oneDNN's direct kernel
  instead of Winograd's algorithm (`cuvo.models.flow.accelerate.winograd`), the baseline in the same minutes;
- on CUDA: FPS (pairs/s) and peak allocated memory for each batch size.

The machine may be shared: every time is the minimum over repeats, and pairwise and sequence runs are
interleaved so that load from other processes affects both alike. Run with `--json PATH` to keep the numbers.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from contextlib import nullcontext
from pathlib import Path

import torch

from cuvo.allocator import keep_freed_memory
from cuvo.models.flop_count import flop_counter
from cuvo.report.peak import measure_matmul_peak_gflops

from cuvo.models.flow import SEARAFT, StreamingFlow  # noqa: E402
from cuvo.models.flow.accelerate.winograd import direct_convolutions  # noqa: E402


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    parser.add_argument("--variant", default="S", choices=["S", "M"])
    parser.add_argument("--height", type=int, default=448)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--iters", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seq-frames", type=int, default=5, help="frames per sequence-mode run (0 = skip)")
    parser.add_argument("--threads", type=int, default=None, help="CPU intra-op threads (default: torch's)")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8], help="CUDA FPS/memory batch sizes")
    parser.add_argument("--amp", choices=["none", "bf16", "fp16"], default="none", help="CUDA autocast dtype")
    parser.add_argument("--channels-last", action="store_true", help="channels-last weights and inputs")
    parser.add_argument("--clock", choices=["wall", "process"], default="wall",
                        help="process = CPU time of this process (only meaningful with --threads 1): on a shared "
                             "machine it leaves out the time other processes hold the core")
    parser.add_argument("--allocator", choices=["keep", "default"], default="keep",
                        help="keep: cuvo.allocator.keep_freed_memory(), as the cuvo command runs (default); "
                             "default: glibc's own thresholds (fresh pages for every large tensor)")
    parser.add_argument("--outputs", choices=["all", "final"], default="all",
                        help="all: every iteration upsampled (the official outputs); final: only the last "
                             "(`intermediate=False`, what CUVO and the runner use)")
    parser.add_argument("--breakdown", action="store_true",
                        help="also time the feature encoder, the context encoder and the rest (correlation, "
                             "refinement, heads) inside pairwise calls: their share of a pair and fraction of the peak")
    parser.add_argument("--compare-direct", action="store_true",
                        help="also time each repeat's pair with every 3x3 convolution on oneDNN's direct kernel "
                             "(`cuvo.models.flow.accelerate.winograd.direct_convolutions`), interleaved: the baseline of "
                             "the Winograd path in the same minutes")
    parser.add_argument("--quick", action="store_true", help="smoke test: 128x160, 1 repeat")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    return parser.parse_args(argv)


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device, clock=time.perf_counter) -> float:
    synchronize(device)
    start = clock()
    fn()
    synchronize(device)
    return clock() - start


def frames_for(count: int, batch: int, height: int, width: int, device, memory_format) -> list[torch.Tensor]:
    """`count` random (batch, 3, H, W) frames in [0, 255] on `device`."""
    generator = torch.Generator().manual_seed(0)
    frames = torch.rand(count, batch, 3, height, width, generator=generator) * 255
    return [f.to(device).contiguous(memory_format=memory_format or torch.contiguous_format) for f in frames]


def time_sequence(model, frames, iters, device, clock, intermediate=True) -> dict:
    """Sequence mode through `StreamingFlow`: `per_frame` = time of each push after the first (one feature
    pass + one pair refinement: the steady-state cost of a new frame); `per_flow` = whole run / (N - 1).
    Before each push the same pair is also run pairwise (`model(previous, frame)`; the stream keeps its
    state): `push_vs_adjacent_pair` holds each push's time over that call's, a ratio taken within seconds,
    which the drifting speed of a shared machine leaves alone."""
    stream = StreamingFlow(model, iters=iters, intermediate=intermediate)
    first = timed(lambda: stream.push(frames[0]), device, clock)
    pushes, ratios = [], []
    for previous, frame in zip(frames[:-1], frames[1:]):
        pair = timed(lambda: model(previous, frame, iters=iters, intermediate=intermediate), device, clock)
        pushes.append(timed(lambda: stream.push(frame), device, clock))
        ratios.append(pushes[-1] / pair)
    flows = len(frames) - 1
    return {"per_frame": sum(pushes) / flows, "per_flow": (first + sum(pushes)) / flows,
            "push_vs_adjacent_pair": ratios}


def time_breakdown(model, image1, image2, per_module, flops, peak, repeats, device, clock, iters,
                   intermediate) -> dict:
    """The parts of `repeats` pairwise calls `model(image1, image2)`, timed inside each call (forward hooks on
    `fnet` and `cnet`): the two feature-encoder passes, the context-encoder pass and the rest (image
    preparation, `init_conv`, correlation, refinement, heads, upsampling), each with its official FLOPs, from
    the fastest call. Parts of one call always add up to it, however the machine's speed drifts between calls
    (encoders timed alone, minutes after the pairs, once gave a "rest" of 193 % of the peak)."""
    spans: dict[str, list[float]] = {"fnet": [], "cnet": []}
    started: dict[str, float] = {}

    def enter(name):
        def hook(module, args):
            synchronize(device)
            started[name] = clock()
        return hook

    def leave(name):
        def hook(module, args, output):
            synchronize(device)
            spans[name].append(clock() - started[name])
        return hook

    handles = [getattr(model, name).register_forward_pre_hook(enter(name)) for name in spans]
    handles += [getattr(model, name).register_forward_hook(leave(name)) for name in spans]
    calls = []
    try:
        for _ in range(repeats):
            for values in spans.values():
                values.clear()
            total = timed(lambda: model(image1, image2, iters=iters, intermediate=intermediate), device, clock)
            calls.append((total, sum(spans["fnet"]), sum(spans["cnet"]), len(spans["fnet"])))
    finally:
        for handle in handles:
            handle.remove()
    total, fnet_seconds, cnet_seconds, fnet_passes = min(calls)
    parts = {
        "feature_encoder": (fnet_seconds / fnet_passes, per_module["fnet"] / fnet_passes, fnet_passes),
        "context_encoder": (cnet_seconds, per_module["cnet"], 1),
        "rest": (total - fnet_seconds - cnet_seconds, flops - per_module["fnet"] - per_module["cnet"], 1),
    }
    return {name: {"seconds": seconds, "passes_per_pair": count, "gflops": part_flops / 1e9,
                   "share_of_pair": seconds * count / total, "pair_seconds": total,
                   "fraction_of_peak": part_flops / seconds / 1e9 / peak if seconds > 0 else float("nan")}
            for name, (seconds, part_flops, count) in parts.items()}


def count_flops(model, image1, image2, iters, intermediate=True) -> tuple[int, dict]:
    """FLOPs `model(image1, image2)` executes under the caller's grad mode and device, in total and per
    top-level submodule (the all-pairs correlation matmuls, outside any submodule, as "correlation")."""
    counter = flop_counter(display=False)
    with counter:
        model(image1, image2, iters=iters, intermediate=intermediate)
    per_module = {
        name.split(".", 1)[1]: sum(ops.values())
        for name, ops in counter.get_flop_counts().items()
        if name.count(".") == 1
    }
    total = counter.get_total_flops()
    per_module["correlation"] = total - sum(per_module.values())  # the all-pairs matmuls, outside submodules
    return total, per_module


def count_model_flops(variant, height, width, iters, intermediate=True) -> tuple[int, dict]:
    """FLOPs of the official formulation: the same network on the `meta` device (shapes only), where the
    CPU inference fast paths do not apply."""
    with torch.device("meta"):
        model = SEARAFT(variant).eval()
        image = torch.zeros(1, 3, height, width)
    with torch.no_grad():
        return count_flops(model, image, image, iters, intermediate)


def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.allocator == "keep":
        keep_freed_memory()
    if args.quick:
        args.height, args.width, args.repeats, args.seq_frames = 128, 160, 1, 3
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device is available on this machine")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.clock == "process" and (device.type != "cpu" or torch.get_num_threads() != 1):
        raise SystemExit("--clock process needs --device cpu --threads 1")
    clock = time.process_time if args.clock == "process" else time.perf_counter
    memory_format = torch.channels_last if args.channels_last else None
    model = SEARAFT(args.variant).eval().to(device)
    if memory_format is not None:
        model = model.to(memory_format=memory_format)
    amp_dtype = {"none": None, "bf16": torch.bfloat16, "fp16": torch.float16}[args.amp]
    autocast = (lambda: torch.autocast(device.type, dtype=amp_dtype)) if amp_dtype else nullcontext

    results = {
        "variant": args.variant,
        "size": [args.height, args.width],
        "iters": args.iters,
        "device": str(device) if device.type == "cpu" else torch.cuda.get_device_name(device),
        "cpu": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "channels_last": bool(args.channels_last),
        "amp": args.amp,
        "clock": args.clock,
        "allocator": args.allocator,
        "outputs": args.outputs,
    }
    intermediate = args.outputs == "all"
    frames = frames_for(max(args.seq_frames, 2), 1, args.height, args.width, device, memory_format)
    image1, image2 = frames[0], frames[1]

    with torch.inference_mode():
        flops, per_module = count_model_flops(args.variant, args.height, args.width, args.iters, intermediate)
        model(image1, image2, iters=args.iters, intermediate=intermediate)  # builds the cached folded weights
        executed_flops, _ = count_flops(model, image1, image2, args.iters, intermediate)
        results["gflops_per_pair"] = flops / 1e9
        results["gflops_per_module"] = {k: v / 1e9 for k, v in per_module.items()}
        results["executed_gflops_per_pair"] = executed_flops / 1e9
        peak_dtype = amp_dtype if amp_dtype is not None else torch.float32

        def quick_peak() -> float:
            return measure_matmul_peak_gflops(dtype=peak_dtype, device=device, sizes=(2048,), repeats=3, clock=clock)

        with autocast():
            model(image1, image2, iters=args.iters, intermediate=intermediate)  # warm-up
            peaks, pair_times, sequence_times, direct_times = [quick_peak()], [], [], []
            if args.compare_direct:
                with direct_convolutions():
                    model(image1, image2, iters=args.iters, intermediate=intermediate)  # warm-up
            for _ in range(args.repeats):  # interleaved, so that load from other processes hits all alike
                pair_times.append(timed(lambda: model(image1, image2, iters=args.iters, intermediate=intermediate),
                                        device, clock))
                if args.compare_direct:
                    with direct_convolutions():
                        direct_times.append(timed(
                            lambda: model(image1, image2, iters=args.iters, intermediate=intermediate), device, clock))
                if args.seq_frames >= 2:
                    sequence_times.append(time_sequence(model, frames, args.iters, device, clock, intermediate))
                peaks.append(quick_peak())
        peaks.append(measure_matmul_peak_gflops(dtype=peak_dtype, device=device, clock=clock))

        peak = max(peaks)
        pair_time = min(pair_times)
        # each repeat against the better of the two peaks measured just before and after it: on a machine
        # whose speed drifts (shared hosts), the same minutes for both; the best repeat is reported
        adjacent = [flops / t / 1e9 / max(peaks[i], peaks[i + 1]) for i, t in enumerate(pair_times)]
        results.update(
            fraction_of_adjacent_peak=max(adjacent),
            fraction_of_adjacent_peak_all=adjacent,
        )
        results.update(
            peak_gflops=peak,
            peak_gflops_all=peaks,
            pair_seconds=pair_time,
            pair_seconds_all=pair_times,
            achieved_gflops=flops / pair_time / 1e9,
            fraction_of_peak=flops / pair_time / 1e9 / peak,
            executed_fraction_of_peak=executed_flops / pair_time / 1e9 / peak,
        )
        if direct_times:
            results.update(
                direct_pair_seconds=min(direct_times),
                direct_pair_seconds_all=direct_times,
                direct_fraction_of_peak=flops / min(direct_times) / 1e9 / peak,
                # each repeat's Winograd pair against its direct pair, timed just after it
                winograd_vs_direct=statistics.median(w / d for w, d in zip(pair_times, direct_times)),
            )
        if sequence_times:
            per_frame = min(t["per_frame"] for t in sequence_times)
            per_flow = min(t["per_flow"] for t in sequence_times)
            results.update(
                sequence_frames=args.seq_frames,
                sequence_seconds_per_frame=per_frame,
                sequence_seconds_per_flow=per_flow,
                sequence_seconds_all=sequence_times,
                sequence_vs_pairwise=per_frame / pair_time,
                sequence_per_flow_vs_pairwise=per_flow / pair_time,
                # every push against the pairwise call of the same pair just before it (drift-free)
                sequence_vs_adjacent_pairwise=statistics.median(
                    ratio for t in sequence_times for ratio in t["push_vs_adjacent_pair"]),
            )

        if args.breakdown:
            with autocast():
                results["breakdown"] = time_breakdown(model, image1, image2, per_module, flops, peak, args.repeats,
                                                      device, clock, args.iters, intermediate)

        if device.type == "cuda":
            results["cuda"] = {}
            for batch in args.batch_sizes:
                batch_frames = frames_for(2, batch, args.height, args.width, device, memory_format)
                torch.cuda.empty_cache()
                torch.cuda.reset_peak_memory_stats(device)
                with autocast():
                    model(batch_frames[0], batch_frames[1], iters=args.iters, intermediate=intermediate)
                    best = min(
                        timed(lambda: model(batch_frames[0], batch_frames[1], iters=args.iters, intermediate=intermediate), device)
                        for _ in range(max(args.repeats, 5))
                    )
                results["cuda"][f"batch{batch}"] = {
                    "seconds_per_batch": best,
                    "fps_pairs": batch / best,
                    "peak_memory_gib": torch.cuda.max_memory_allocated(device) / 2**30,
                }

    report(results)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2))
    return results


def report(r: dict) -> None:
    print(f"SEA-RAFT-{r['variant']} {r['size'][0]}x{r['size'][1]}, {r['iters']} iterations, {r['device']}, "
          f"{r['threads']} threads, torch {r['torch']}, channels_last={r['channels_last']}, amp={r['amp']}, "
          f"clock={r['clock']}, allocator={r.get('allocator', 'default')}, outputs={r.get('outputs', 'all')}")
    print(f"  FLOPs per pair          {r['gflops_per_pair']:8.1f} G  "
          + ", ".join(f"{k} {v:.1f}" for k, v in r["gflops_per_module"].items()))
    if "executed_gflops_per_pair" in r:
        print(f"  FLOPs executed          {r['executed_gflops_per_pair']:8.1f} G  (the inference fast paths)")
    print(f"  matmul peak             {r['peak_gflops']:8.1f} GFLOP/s (best of "
          + ", ".join(f"{p:.0f}" for p in r["peak_gflops_all"]) + ")")
    print(f"  time per pair           {r['pair_seconds']:8.3f} s   -> {r['achieved_gflops']:.1f} GFLOP/s = "
          f"{100 * r['fraction_of_peak']:.1f} % of peak"
          + (f" (executed FLOPs: {100 * r['executed_fraction_of_peak']:.1f} %)" if "executed_fraction_of_peak" in r else ""))
    if "direct_pair_seconds" in r:
        print(f"  direct 3x3 convolutions {r['direct_pair_seconds']:8.3f} s   -> "
              f"{100 * r['direct_fraction_of_peak']:.1f} % of peak; Winograd / direct {r['winograd_vs_direct']:.3f} "
              f"(median over repeats, each pair against the direct one just after it)")
    if "fraction_of_adjacent_peak" in r:
        print(f"  against adjacent peaks  {100 * r['fraction_of_adjacent_peak']:8.1f} % (best repeat, each against the "
              f"peaks measured just before and after it)")
    if "sequence_seconds_per_frame" in r:
        print(f"  sequence mode per frame {r['sequence_seconds_per_frame']:8.3f} s   -> "
              f"{r['sequence_vs_pairwise']:.3f} x pairwise (steady state: one feature pass + one pair)")
        if "sequence_vs_adjacent_pairwise" in r:
            print(f"  {'':24s}           {r['sequence_vs_adjacent_pairwise']:.3f} x pairwise: median over all pushes of "
                  f"each one against the pairwise call of its pair just before it")
        print(f"  sequence mode per flow  {r['sequence_seconds_per_flow']:8.3f} s   -> "
              f"{r['sequence_per_flow_vs_pairwise']:.3f} x pairwise ({r['sequence_frames']} frames, first included)")
    for name, part in r.get("breakdown", {}).items():
        print(f"  {name:22s}  {1000 * part['seconds']:8.1f} ms x {part['passes_per_pair']} = "
              f"{100 * part['share_of_pair']:.1f} % of the pair, {part['gflops']:.1f} GFLOP per pass = "
              f"{100 * part['fraction_of_peak']:.1f} % of peak")
    for name, c in r.get("cuda", {}).items():
        print(f"  {name:22s}  {c['fps_pairs']:8.1f} pairs/s, peak memory {c['peak_memory_gib']:.2f} GiB")


if __name__ == "__main__":
    main()
