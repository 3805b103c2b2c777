"""Speed of the synthetic generator and the stage-1 flow sampler (numbers for docs/synthetic.md).

    .venv/bin/python benchmarks/bench_synthetic.py [--frames 20] [--items 200] [--no-tune] [--json out.json]
    .venv/bin/python benchmarks/bench_synthetic.py --figures docs/figures     # the docs' contact sheets

Measures, on the CPU it runs on:
- rendering with depth and flow (image + depth + ids + flow + occlusion mask per frame; `iter_frames`) at
  640x480 for four scene/style combinations, in frames/s;
- the whole `generate_sequence` to the TartanAir layout (PNG + .npy writing included);
- `FlowSampler` at 448x640 (tartanair and kitti motion) in samples/s, in-process and with a 2-worker DataLoader.
Wall-clock and process CPU time are both reported, with the load average, because the machine is shared:
wall time includes waiting for other processes, CPU time is what the work costs.
Targets: rendering >= 5 frames/s; sampler >= 200 samples/s.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

import torch


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def bench_render(frames: int) -> list[dict]:
    from cuvo.synthetic import SynthConfig, build_world, iter_frames

    rows = []
    for style, scene in (("handheld", "room"), ("driving", "street"), ("handheld", "corridor"), ("hover", "open")):
        world = build_world(SynthConfig(frames=frames + 1, seed=1, style=style, scene=scene, moving_objects=2))
        it = iter_frames(world)
        next(it)  # the first record renders two frames; time the steady state (one render + one flow each)

        def run():
            return sum(1 for _ in it)

        n, wall, cpu = _timed(run)
        rows.append({"what": f"render+depth+flow 640x480 {scene}/{style}", "n": n, "wall_per_s": n / wall,
                     "cpu_per_s": n / cpu, "rectangles": int(len(world.scene.static))})
    return rows


def bench_generate(frames: int) -> dict:
    from cuvo.synthetic import SynthConfig, generate_sequence

    with tempfile.TemporaryDirectory() as tmp:
        config = SynthConfig(frames=frames, seed=2, style="handheld", moving_objects=2)
        _, wall, cpu = _timed(lambda: generate_sequence(os.path.join(tmp, "P000"), config))
    return {"what": f"generate_sequence 640x480 tartanair layout ({frames} frames, incl. scene build + writing)",
            "n": frames, "wall_per_s": frames / wall, "cpu_per_s": frames / cpu}


def bench_sampler(items: int) -> list[dict]:
    from cuvo.data.sample import collate_pairs
    from cuvo.synthetic import FlowSampler

    rows = []
    for motion in ("tartanair", "kitti"):
        sampler = FlowSampler(size=(448, 640), length=items + 10, seed=0, motion=motion)
        sampler[items + 5]  # warm-up

        def run():
            for i in range(items):
                sampler[i]
            return items

        n, wall, cpu = _timed(run)
        rows.append({"what": f"FlowSampler 448x640 {motion} (in process)", "n": n, "wall_per_s": n / wall,
                     "cpu_per_s": n / cpu})
    sampler = FlowSampler(size=(448, 640), length=items, seed=0)
    loader = torch.utils.data.DataLoader(sampler, batch_size=20, num_workers=2, collate_fn=collate_pairs,
                                         persistent_workers=True)
    sum(b.flow.shape[0] for b in loader)  # first epoch starts the workers
    n, wall, _ = _timed(lambda: sum(b.flow.shape[0] for b in loader))
    rows.append({"what": "FlowSampler 448x640 tartanair, DataLoader 2 workers, batch 20 (2nd epoch)", "n": n,
                 "wall_per_s": n / wall, "cpu_per_s": float("nan")})
    return rows


FIGURE_SEQUENCES = (  # name, style, scene, moving objects, seed
    ("handheld_room", "handheld", "room", 3, 21),
    ("driving_street", "driving", "street", 4, 7),
    ("handheld_corridor", "handheld", "corridor", 2, 5),
    ("rotation_open", "rotation", "open", 2, 3),
)


def make_figures(out_dir: str) -> None:
    """Contact sheets of four generated sequences and a grid of FlowSampler items (docs/figures/synthetic_*)."""
    import cv2
    import numpy as np

    from cuvo.synthetic import FlowSampler, SynthConfig, generate_sequence, make_contact_sheet
    from cuvo.synthetic.contact_sheet import depth_to_rgb
    from cuvo.flow_viz import flow_to_rgb

    os.makedirs(out_dir, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, style, scene, moving, seed in FIGURE_SEQUENCES:
            config = SynthConfig(frames=40, seed=seed, style=style, scene=scene, moving_objects=moving)
            seq = generate_sequence(os.path.join(tmp, name), config)
            print(make_contact_sheet(seq, os.path.join(out_dir, f"synthetic_{name}.png"), rows=3, tile_width=256))
    rows = []
    for motion in ("tartanair", "kitti"):
        sampler = FlowSampler(size=(448, 640), length=100, seed=0, motion=motion)
        tiles = []
        for i in range(4):
            s = sampler[i]
            tile = np.concatenate([depth_to_rgb(s.depth0.numpy()), flow_to_rgb(s.flow, valid=s.valid)], axis=0)
            tile = cv2.resize(tile, (256, 358), interpolation=cv2.INTER_AREA)
            cv2.putText(tile, f"{motion}: {s.meta['layout']}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255),
                        1, cv2.LINE_AA)
            tiles.append(tile)
        rows.append(np.concatenate(tiles, axis=1))
    path = os.path.join(out_dir, "synthetic_flow_sampler.png")
    cv2.imwrite(path, np.concatenate(rows, axis=0)[..., ::-1])
    print(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--items", type=int, default=200)
    parser.add_argument("--no-tune", action="store_true", help="do not call cuvo.allocator.keep_freed_memory() (glibc mallopt)")
    parser.add_argument("--json", default=None, help="also write the results here")
    parser.add_argument("--figures", default=None, metavar="DIR", help="write the docs' figures instead")
    args = parser.parse_args(argv)
    from cuvo.allocator import keep_freed_memory

    if args.figures:
        make_figures(args.figures)
        return 0
    tuned = False if args.no_tune else keep_freed_memory()
    load0 = os.getloadavg()
    rows = bench_render(args.frames) + [bench_generate(args.frames)] + bench_sampler(args.items)
    load1 = os.getloadavg()
    info = {"cpu_count": os.cpu_count(), "torch": torch.__version__, "torch_threads_while_rendering": 1,
            "allocator_tuned": tuned, "loadavg_1min_before_after": [load0[0], load1[0]],
            "machine": platform.machine(), "python": platform.python_version()}
    print(f"# {info}")
    print(f"{'benchmark':<78} {'n':>5} {'wall /s':>9} {'cpu /s':>9}")
    for r in rows:
        print(f"{r['what']:<78} {r['n']:>5} {r['wall_per_s']:>9.1f} {r['cpu_per_s']:>9.1f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"info": info, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
