"""Benchmark: ATE + RPE + KITTI metrics on a 5,000-pose trajectory (target: under 1 s on one CPU core).

Run: .venv/bin/python benchmarks/bench_metrics.py [--poses N] [--repeat R]

Times, on a synthetic car-like drive (0.9 m steps, ~4.5 km, so every KITTI length 100..800 m has segments):
* `evaluate_matched` under the sim3 protocol (Umeyama, ATE, RPE delta 1, KITTI devkit) and under the
  tartanvo protocol (Horn alignment, ATE, 10,000-pair RPE, KITTI from every frame = 8 x 5,000 segments);
* the metric functions alone; and reading + writing the trajectory as a TUM file.
Prints the best of R runs (after one warm-up) for each.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch

from cuvo.geometry import so3_exp
from cuvo.report.timing import time_calls
from cuvo.trajectory import Trajectory, align_sim3, ate, kitti_metrics, rpe
from cuvo.trajectory.io import read_tum, write_tum
from cuvo.trajectory.protocols import evaluate_matched, evaluate_pair


def make_pair(n: int, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    yaw = np.cumsum(rng.normal(scale=0.01, size=n))
    R = so3_exp(torch.from_numpy(np.stack([np.zeros(n), yaw, np.zeros(n)], 1))).numpy()
    p = np.cumsum(R[:, :, 2] * 0.9, axis=0)
    t = np.arange(n) * 0.1
    gt = Trajectory.from_positions_rotations(t, p, R)
    noise_R = so3_exp(torch.from_numpy(rng.normal(scale=2e-3, size=(n, 3)))).numpy()
    est_p = 0.4 * (p + np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0))
    est = Trajectory.from_positions_rotations(t + 0.001, est_p, R @ noise_R)
    return est, gt


def best_of(fn, repeat: int) -> float:
    return min(time_calls(fn, warmup=1, repeats=repeat))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    est, gt = make_pair(args.poses)
    aligned = align_sim3(est, gt).apply(est)
    print(f"{args.poses} poses, ground truth {gt.length_m:.0f} m, torch threads {torch.get_num_threads()}")

    rows = [
        ("evaluate_matched sim3 (ATE+RPE+KITTI devkit)", lambda: evaluate_matched(est, gt, protocol="sim3")),
        ("evaluate_matched sim3, KITTI tartanvo variant",
         lambda: evaluate_matched(est, gt, protocol="sim3", kitti="tartanvo")),
        ("evaluate_matched tartanvo (10k-pair RPE)", lambda: evaluate_matched(est, gt, protocol="tartanvo")),
        ("evaluate_pair sim3 incl. association", lambda: evaluate_pair(est, gt, protocol="sim3")),
        ("  ate", lambda: ate(aligned, gt)),
        ("  rpe delta 1 (log angle)", lambda: rpe(aligned, gt)),
        ("  rpe delta 1 (trace angle)", lambda: rpe(aligned, gt, angle="trace")),
        ("  kitti devkit", lambda: kitti_metrics(aligned, gt, "devkit")),
        ("  kitti tartanvo", lambda: kitti_metrics(aligned, gt, "tartanvo")),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "traj.txt"
        rows.append(("write_tum", lambda: write_tum(path, est)))
        write_tum(path, est)
        rows.append(("read_tum", lambda: read_tum(path)))
        worst = 0.0
        for name, fn in rows:
            seconds = best_of(fn, args.repeat)
            if name.startswith("evaluate"):
                worst = max(worst, seconds)
            print(f"{name:<48} {seconds * 1000:8.1f} ms")
    result = evaluate_matched(est, gt, protocol="sim3")
    print(f"(KITTI devkit segments: {result.kitti.num_segments}; "
          f"tartanvo variant: {kitti_metrics(aligned, gt, 'tartanvo').num_segments})")
    target = 1.0
    print(f"slowest full evaluation: {worst:.3f} s ({'under' if worst < target else 'OVER'} the {target:g} s target)")
    return 0 if worst < target else 1


if __name__ == "__main__":
    raise SystemExit(main())
