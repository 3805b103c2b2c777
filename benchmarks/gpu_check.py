"""The GPU figures the docs still lack, in one command sized for a short device slot (a few minutes on an H100).

    python benchmarks/gpu_check.py --out gpu_results            # on a CUDA machine (PYTHONPATH=src if not installed)
    .venv/bin/python benchmarks/gpu_check.py --out /tmp/gpu --device cpu --quick   # dry run of the plumbing here

Steps, run one after another as separate processes (a failing step, or one past `--step-timeout`, is logged and
the next one still runs);
each writes one JSON into --out, and every step's output goes to `log.txt` there (7 files in all):
1. `agreement.json`: SEA-RAFT-S (seeded weights, the ConvNeXt layer scale raised so the blocks matter) and the
   full CUVO model on the device against the same models in CPU float32, TF32 off. The CPU path is the one
   tested against the official reference vectors (tests/models/flow/test_searaft_reference.py), so agreement
   within their tolerance, max|device - cpu| <= 1e-4 * max(1, max|cpu|) per output, carries that over.
2. `searaft_S_cuda_batch1.json`, `searaft_S_cuda_batch8.json`: `bench_searaft.py` at 448x640 (the plain
   modules in fp32, the engine in fp32 and bf16, pairwise and sequence mode, against the fp32 and bf16
   matmul peaks), batch 1 and batch 8.
3. `runner.json`: `bench_runner.py` (precision auto: bf16 on CUDA, batch 1 and 8): CUVO's per-frame latency and FPS.
4. `profile_fp32.json`, `profile_bf16.json`: `cuvo profile --precision fp32|bf16`, the paper's Table V on this device.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the JSON files and log.txt")
    parser.add_argument("--device", default="cuda", help="cuda (default) or cpu for a dry run")
    parser.add_argument("--quick", action="store_true", help="small sizes and few repeats (a dry run of the plumbing)")
    parser.add_argument("--step-timeout", type=float, default=240.0,
                        help="seconds after which a step is stopped and the next one runs (default 240)")
    parser.add_argument("--step", choices=["agreement"], help=argparse.SUPPRESS)  # internal: one step in-process
    return parser.parse_args(argv)


def steps(args) -> list[tuple[str, list[str]]]:
    """(name, command) of every step; the commands run with this interpreter from the repository root."""
    out, device, py = args.out, args.device, sys.executable
    size = ["--quick"] if args.quick else []
    runner_size = ["--weights", "cuvo_synthetic", "--frames", "3"] if args.quick else []
    profile_size = ["--weights", "cuvo_synthetic", "--size", "112x160", "--repeats", "1"] if args.quick else []
    return [
        ("agreement", [py, str(HERE / "gpu_check.py"), "--step", "agreement", "--out", str(out), "--device", device]
         + (["--quick"] if args.quick else [])),
        ("searaft", [py, str(HERE / "bench_searaft.py"), "--device", device, "--batch-sizes", "1", "8",
                     "--precision", "fp32", "bf16", *size, "--json-dir", str(out)]),
        ("runner", [py, str(HERE / "bench_runner.py"), "--device", device, *runner_size,
                    "--json", str(out / "runner.json")]),
        ("profile_fp32", [py, "-m", "cuvo.cli.main", "profile", "--device", device, "--precision", "fp32", *profile_size,
                          "--json", str(out / "profile_fp32.json")]),
        ("profile_bf16", [py, "-m", "cuvo.cli.main", "profile", "--device", device, "--precision", "bf16", *profile_size,
                          "--json", str(out / "profile_bf16.json")]),
    ]


def max_relative_error(ours, reference) -> float:
    """max|ours - reference| / max(1, max|reference|) (the reference vectors' tolerance measure)."""
    ours = ours.detach().float().cpu()
    reference = reference.detach().float().cpu()
    return float((ours - reference).abs().max()) / max(1.0, float(reference.abs().max()))


def agreement(args) -> dict:
    """Step 1: the device's outputs against CPU float32 (see the module docstring)."""
    import torch

    from cuvo.models.cuvo import CUVOConfig
    from cuvo.models.flow import SEARAFT
    from cuvo.weights.checkpoint import load_cuvo

    device = torch.device(args.device)
    if device.type == "cuda":  # TF32 would round the float32 products to 10 mantissa bits
        torch.backends.cuda.matmul.allow_tf32 = False
        torch.backends.cudnn.allow_tf32 = False
    height, width = (128, 160) if args.quick else (448, 640)
    generator = torch.Generator().manual_seed(0)
    image1 = torch.rand(1, 3, height, width, generator=generator) * 255
    image2 = torch.roll(image1, shifts=(3, 5), dims=(2, 3))  # a known motion, so the flows are not noise

    torch.manual_seed(0)
    flow_net = SEARAFT("S").eval()
    with torch.no_grad():
        for block in flow_net.update_block.refine:
            block.gamma.fill_(0.1)  # at the official 1e-6 the ConvNeXt blocks would hardly reach the outputs
    results = {"device": str(device), "size": [height, width], "tolerance": 1e-4, "outputs": {}}
    with torch.inference_mode():
        cpu = flow_net(image1, image2)
        moved = flow_net.to(device)
        dev = moved(image1.to(device), image2.to(device))
    for name in ("flow", "hidden", "context"):
        results["outputs"][f"searaft.{name}"] = max_relative_error(getattr(dev, name), getattr(cpu, name))
    for index, (flow_dev, flow_cpu) in enumerate(zip(dev.flows, cpu.flows)):
        results["outputs"][f"searaft.flows[{index}]"] = max_relative_error(flow_dev, flow_cpu)
    for index, (info_dev, info_cpu) in enumerate(zip(dev.infos, cpu.infos)):
        results["outputs"][f"searaft.infos[{index}]"] = max_relative_error(info_dev, info_cpu)

    if args.quick:  # the bundled model, at its network size
        model = load_cuvo("cuvo_synthetic").eval()
        height, width = model.config.image_size
        image1, image2 = (torch.nn.functional.interpolate(x, size=(height, width)) for x in (image1, image2))
    else:  # the paper's model at the paper's size
        model = load_cuvo("random", config=CUVOConfig(variant="full", flow_variant="S"), seed=0).eval()
    intrinsics = torch.tensor([[0.8 * width, 0.8 * width, (width - 1) / 2, (height - 1) / 2]])
    with torch.inference_mode():
        pose_cpu = model(image1, image2, intrinsics).pose
        pose_dev = model.to(device)(image1.to(device), image2.to(device), intrinsics.to(device)).pose
    results["outputs"]["cuvo.pose"] = max_relative_error(pose_dev, pose_cpu)
    results["worst"] = max(results["outputs"].values())
    results["within_tolerance"] = results["worst"] <= results["tolerance"]
    (args.out / "agreement.json").write_text(json.dumps(results, indent=2) + "\n")
    for name, error in results["outputs"].items():
        print(f"  {name:22s} max|{device.type} - cpu| / max(1, max|cpu|) = {error:.2e}")
    print(f"agreement: worst {results['worst']:.2e}, tolerance {results['tolerance']:.0e}: "
          + ("within" if results["within_tolerance"] else "NOT within"))
    return results


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.step == "agreement":
        return 0 if agreement(args)["within_tolerance"] else 1
    repo = HERE.parent
    failed = []
    with open(args.out / "log.txt", "w") as log:
        for name, command in steps(args):
            start = time.perf_counter()
            header = f"== {name}: {' '.join(command)}"
            print(header, flush=True)
            log.write(header + "\n")
            log.flush()
            try:
                completed = subprocess.run(command, cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                           text=True, timeout=args.step_timeout)
                output, status = completed.stdout, f"exit {completed.returncode}"
                ok = completed.returncode == 0
            except subprocess.TimeoutExpired as expired:  # keep the slot for the remaining steps
                output = expired.stdout.decode(errors="replace") if isinstance(expired.stdout, bytes) else (expired.stdout or "")
                status, ok = f"stopped at the {args.step_timeout:.0f} s step timeout", False
            footer = f"== {name}: {status} after {time.perf_counter() - start:.0f} s"
            log.write(output + footer + "\n")
            log.flush()
            print(output + footer, flush=True)
            if not ok:
                failed.append(name)
    print("all steps passed" if not failed else f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
