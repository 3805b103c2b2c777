"""Training throughput: stage-1 and stage-2 samples/s, the share of step time spent waiting for data, peak memory.

    .venv/bin/python benchmarks/bench_train.py                       # both stages on the CPU, quick
    .venv/bin/python benchmarks/bench_train.py --device cuda --stage1-batch 200 --stage2-batch 32
    .venv/bin/python benchmarks/bench_train.py --json out.json
    .venv/bin/python benchmarks/bench_train.py --stage 1 --amp off,bf16 --rounds 2 --stage1-size 112,160 \
        --stage1-variant full --stage1-batch 8 --threads 1      # float32 vs bf16 autocast, interleaved

It runs the real training loop (`cuvo.train.stage1.train` / `stage2.train`, DataLoader workers, views,
batched forward, AdamW) on synthetic data at the paper's sizes (stage 1: 448x640 flow from the flow sampler
-> 112x160 pose input; stage 2: 448x640 images, SEA-RAFT-S with 4 iterations unless --stage2-iters), and
reads the loop's own metrics of the second half of the steps (the first half warms up workers and caches):

- samples/s: original training pairs per second (each pair also goes through the network once per
  augmented view);
- data wait: the share of the step time spent blocked on the DataLoader;
- peak memory: max resident set size of the process (CPU) or `torch.cuda.max_memory_allocated` (GPU).

`--amp off,bf16` measures each precision (`trainer.amp`) in the same run, interleaved over `--rounds`, and
prints the bf16 : float32 ratio of samples/s next to the matmul peaks of both precisions measured in the same
run and whether the CPU has native bf16 matrix units (AMX or AVX-512-BF16 in /proc/cpuinfo).

The numbers in docs/training.md come from this script; say which machine they were measured on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # Linux: KiB


def _run(stage: int, overrides: list[str], steps: int, device: str) -> dict:
    import torch

    from cuvo.train import stage1, stage2
    from cuvo.train.logging import read_metrics

    preset = REPO / "configs" / "smoke" / f"stage{stage}.yaml"
    half = max(1, steps // 2)
    common = [f"trainer.max_steps={steps}", "trainer.epochs=1000", f"trainer.log_every={half}", "trainer.val_every=0",
              "trainer.ckpt_every=0", "trainer.tensorboard=false", "trainer.progress=off", f"trainer.device={device}",
              "validation.ate=false", "data.val_sequences=null"]
    with tempfile.TemporaryDirectory() as tmp:
        if device.startswith("cuda"):
            torch.cuda.reset_peak_memory_stats()
        t0 = time.perf_counter()
        module = stage1 if stage == 1 else stage2
        result = module.train(preset, common + overrides, run_dir=Path(tmp) / "run")
        wall = time.perf_counter() - t0
        rows = [r for r in read_metrics(Path(tmp) / "run", "train") if r["step"] == max(half * (steps // half), 1)]
        metrics = {r["name"]: r["value"] for r in rows}
    out = {
        "stage": stage,
        "steps": result.step,
        "samples_per_s": metrics.get("samples_per_s"),
        "data_wait_fraction": metrics.get("data_wait_fraction"),
        "wall_s": wall,
        "peak_memory_gb": (torch.cuda.max_memory_allocated() / 2**30) if device.startswith("cuda") else _peak_rss_gb(),
        "memory_kind": "cuda max_memory_allocated" if device.startswith("cuda") else "process max RSS",
        "overrides": overrides,
    }
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    parser.add_argument("--stage", type=int, choices=(1, 2), action="append", help="only this stage (repeatable)")
    parser.add_argument("--stage1-batch", type=int, default=16)
    parser.add_argument("--stage1-steps", type=int, default=12)
    parser.add_argument("--stage1-strategy", default="full", help="augmentation strategy of stage 1")
    parser.add_argument("--stage1-size", default="448,640", help="flow size H,W (the network size: 448,640)")
    parser.add_argument("--stage2-batch", type=int, default=1)
    parser.add_argument("--stage2-steps", type=int, default=4)
    parser.add_argument("--stage2-strategy", default="none")
    parser.add_argument("--stage2-iters", type=int, default=4, help="SEA-RAFT iterations")
    parser.add_argument("--stage2-size", default="448,640", help="image size H,W the network sees")
    parser.add_argument("--stage2-render", default="224,320", help="size H,W the synthetic frames are rendered at "
                        "(resized to --stage2-size in the workers; rendering at full size is slow)")
    parser.add_argument("--workers", type=int, default=2, help="DataLoader workers")
    parser.add_argument("--threads", type=int, default=None, help="torch threads of the training process")
    parser.add_argument("--stage1-variant", default=None, choices=("baseline", "context", "uncertainty", "full"),
                        help="pose-network variant of stage 1 (default: the smoke preset's)")
    parser.add_argument("--amp", default="auto", help="trainer.amp values to compare, comma-separated (off,bf16)")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved repetitions of each --amp value")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args(argv)
    stages = args.stage or [1, 2]
    threads = [f"trainer.threads={args.threads}"] if args.threads else []
    amps = [a.strip() for a in args.amp.split(",") if a.strip()]
    variant = []
    if args.stage1_variant:
        use_c, use_u = args.stage1_variant in ("context", "full"), args.stage1_variant in ("uncertainty", "full")
        variant = [f"model.pose.use_context={str(use_c).lower()}", f"model.pose.use_uncertainty={str(use_u).lower()}"]
    results = []
    for _ in range(max(args.rounds, 1)):
        for amp in amps:
            if 1 in stages:
                h, w = (int(v) for v in args.stage1_size.split(","))
                r = _run(1, [f"trainer.batch_size={args.stage1_batch}", f"augment.strategy={args.stage1_strategy}",
                             f"data.train.size=[{h},{w}]", f"data.val.size=[{h},{w}]", f"model.network_size=[{h},{w}]",
                             "data.val.pairs=8", f"data.train.pairs={args.stage1_batch * args.stage1_steps * 2}",
                             f"data.num_workers={args.workers}", f"trainer.amp={amp}", *variant, *threads],
                         args.stage1_steps, args.device)
                results.append({**r, "amp": amp})
            if 2 in stages:
                h, w = (int(v) for v in args.stage2_size.split(","))
                rh, rw = (int(v) for v in args.stage2_render.split(","))
                r = _run(2, [f"trainer.batch_size={args.stage2_batch}", f"augment.strategy={args.stage2_strategy}",
                             f"data.train.size=[{rh},{rw}]", f"model.cuvo.image_size=[{h},{w}]",
                             f"data.train.sequence_length={args.stage2_batch * args.stage2_steps + 1}",
                             "data.val.sequence_length=2", f"data.val.size=[{rh},{rw}]",
                             f"model.cuvo.flow_iters={args.stage2_iters}", f"data.num_workers={args.workers}",
                             f"trainer.amp={amp}", *threads], args.stage2_steps, args.device)
                results.append({**r, "amp": amp})
    import torch

    from cuvo.models.flow.accelerate.precision import CPU_BF16_FLAGS, cpu_flags
    from cuvo.report.peak import measure_matmul_peak_gflops

    machine = {"platform": platform.platform(), "cpu_count": os.cpu_count(), "torch": torch.__version__,
               "threads": args.threads or torch.get_num_threads(),
               "cpu_bf16_units": sorted(cpu_flags() & set(CPU_BF16_FLAGS)),
               "gpu": torch.cuda.get_device_name() if args.device.startswith("cuda") else None}
    peaks = {}
    if len(amps) > 1 and not args.device.startswith("cuda"):
        # without bf16 units a bf16 matmul falls back to scalar code (under 1 GFLOP/s): small sizes only
        bf16_sizes = (1024, 2048, 3072) if machine["cpu_bf16_units"] else (256, 512)
        peaks = {"float32": measure_matmul_peak_gflops(torch.float32, threads=args.threads),
                 "bfloat16": measure_matmul_peak_gflops(torch.bfloat16, threads=args.threads, sizes=bf16_sizes,
                                                        repeats=2)}
        machine["matmul_peak_gflops"] = peaks
    print(f"machine: {machine}")
    print("| stage | amp | batch | samples/s | data wait | peak memory | steps |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        batch = next(o.split("=")[1] for o in r["overrides"] if o.startswith("trainer.batch_size="))
        sps = r["samples_per_s"]
        wait = r["data_wait_fraction"]
        print(f"| {r['stage']} | {r['amp']} | {batch} | {sps:.2f} | {100 * wait:.1f} % | {r['peak_memory_gb']:.2f} GB "
              f"({r['memory_kind']}) | {r['steps']} |")
    summary = {}
    if len(amps) > 1:
        for stage in sorted({r["stage"] for r in results}):
            best = {a: max(r["samples_per_s"] for r in results if r["stage"] == stage and r["amp"] == a) for a in amps}
            summary[f"stage{stage}"] = {"best_samples_per_s": best,
                                        "ratio_to_first": {a: best[a] / best[amps[0]] for a in amps}}
            print(f"stage {stage}: best samples/s " + ", ".join(f"{a} {v:.2f}" for a, v in best.items())
                  + f"; {amps[-1]} / {amps[0]} = {best[amps[-1]] / best[amps[0]]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "results": results, "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
