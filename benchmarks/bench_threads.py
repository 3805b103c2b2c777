"""`cuvo run` on a real clip with a busy process beside it: the default thread count against --threads 1 and
--threads <all cores>, and the same on an idle machine.

    .venv/bin/python benchmarks/bench_threads.py --clip ../shared/data/kitti_odom_06_clip
    .venv/bin/python benchmarks/bench_threads.py --clip ../shared/data/kitti_odom_06_clip --json docs/benchmarks/threads_busy_2cores.json

The busy process is one Python loop of pure arithmetic (one core), started before and stopped after each busy
timing; it ends on its own after `--busy-limit` seconds in any case. Each configuration runs `--repeats` times,
interleaved, and the median wall time counts (the whole command: start-up, frame decoding, the networks, the
files). The ratio the issue asks for is busy default / busy --threads 1 (target <= 1).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUSY = "import time\nend = time.time() + {limit}\nx = 0\nwhile time.time() < end:\n    x = (x * 7 + 1) % 1000003\n"


def _cuvo_run(clip: Path, threads: int | None, out: Path) -> float:
    cmd = [sys.executable, "-m", "cuvo", "run", "--input", str(clip / "image_0"), "--camera", str(clip / "calib.txt"),
           "--out", str(out), "--overwrite", "--no-progress", "--no-plot"]
    if threads:
        cmd += ["--threads", str(threads)]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--clip", required=True, help="a KITTI-layout clip folder (image_0/, calib.txt)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--busy-limit", type=float, default=600.0, help="the busy process stops by itself after this")
    p.add_argument("--json", default=None, help="write the figures here")
    args = p.parse_args(argv)
    cores = len(os.sched_getaffinity(0))
    configs = {"default": None, "threads 1": 1, f"threads {cores}": cores}
    times: dict[str, list[float]] = {f"{load} {name}": [] for load in ("idle", "busy") for name in configs}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for load in ("idle", "busy"):
                busy = None
                if load == "busy":
                    busy = subprocess.Popen([sys.executable, "-c", BUSY.format(limit=args.busy_limit)])
                    time.sleep(0.5)
                try:
                    for name, threads in configs.items():
                        seconds = _cuvo_run(Path(args.clip), threads, Path(tmp) / "out")
                        times[f"{load} {name}"].append(seconds)
                        print(f"round {r + 1}: {load:4s} {name:10s} {seconds:6.2f} s", file=sys.stderr, flush=True)
                finally:
                    if busy is not None:
                        busy.kill()
                        busy.wait()
    median = {k: statistics.median(v) for k, v in times.items()}
    result = {"clip": str(args.clip), "cores": cores, "repeats": args.repeats, "seconds": times,
              "median_s": median,
              "busy_default_over_busy_threads1": median["busy default"] / median["busy threads 1"],
              "idle_default_over_idle_all_cores": median["idle default"] / median[f"idle threads {cores}"],
              "busy_all_cores_over_busy_threads1": median[f"busy threads {cores}"] / median["busy threads 1"]}
    for k, v in median.items():
        print(f"{k:20s} {v:6.2f} s")
    for k in ("busy_default_over_busy_threads1", "idle_default_over_idle_all_cores", "busy_all_cores_over_busy_threads1"):
        print(f"{k}: {result[k]:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
