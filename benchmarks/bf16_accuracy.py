"""What bf16 does to SEA-RAFT's flow, the pose and the ATE on real frames, for each bf16 path of the engine
(`cuvo.models.flow.accelerate.tune.candidates("bf16")`), against the plain fp32 modules.

    .venv/bin/python benchmarks/bf16_accuracy.py --data ../shared/data --json docs/benchmarks/bf16_accuracy.json

Pairs: consecutive frames of the KITTI 06 clip and the TUM fr1/rpy clip, TUM fr3/long_office frames about a
second apart, and the Middlebury pairs, each prepared as the runner prepares them (`prepare_frame`, the paper's
crop) at 448x640 and at the bundled model's 112x160. Flow: end-point change against plain fp32 (mean and 99th
percentile over every pixel of every pair). Pose: the bundled model's pose network (at 112x160, in the same
precision as the path) on that flow, the change of the 6-vector network encoding relative to its fp32 norm.
ATE: the bundled model over the KITTI 06 clip (TartanVO protocol with ground-truth step lengths), relative
change against fp32. The numerics do not depend on the CPU kind beyond the accumulation order: on a CPU
without bf16 units the bf16 kernels are emulated by PyTorch (slowly), with the same roundings.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from cuvo.experiments.baselines import load_clip
from cuvo.models.flow import encode_frame, pair_flow
from cuvo.models.flow.accelerate.tune import EnginePath, candidates
from cuvo.vo.frames import paper_view, prepare_frame
from cuvo.weights.checkpoint import load_cuvo

SIZES = ((448, 640), (112, 160))


def real_pairs(data: Path) -> dict[str, list]:
    """{source: [(image0, image1, intrinsics)]}: a few pairs of each real source."""
    from cuvo.data.images import decode_image

    out = {}
    for name, step in (("kitti_odom_06_clip", 5), ("tum_fr1_rpy_clip", 6)):
        clip = load_clip(data / name)
        out[name] = [(clip.frames[i], clip.frames[i + 1], clip.intrinsics) for i in range(0, len(clip.frames) - 1, step)][:8]
    office = sorted((data / "tum_fr3_long_office_frames" / "rgb").glob("*.png"))
    k_fr3 = (535.4, 539.2, 320.1, 247.6)  # TUM fr3 RGB (the TUM site)
    out["tum_fr3_long_office"] = [(decode_image(a), decode_image(b), k_fr3) for a, b in zip(office[:6], office[1:7])]
    mb = data / "middlebury_flow_other"
    out["middlebury"] = []
    for scene in sorted(p for p in mb.iterdir() if (p / "frame10.png").exists()):
        a, b = decode_image(scene / "frame10.png"), decode_image(scene / "frame11.png")
        h, w = a.shape[:2]
        out["middlebury"].append((a, b, (float(w), float(w), (w - 1) / 2, (h - 1) / 2)))
    return out


def through(model, path: EnginePath, a, b, K=None):
    """SEA-RAFT's flow of one pair through `path` at any size (the flow network alone), and with intrinsics also
    the pose at the model's size (the pair API, SEA-RAFT through the same path)."""
    precision = path.precision
    with torch.inference_mode():
        net, iters = path.engine(model.flow_net), model.config.flow_iters
        flow = pair_flow(net, encode_frame(net, a[None], iters), encode_frame(net, b[None], iters), iters,
                         intermediate=False).flow
        if K is None:
            return flow, None
        model.engine_paths.clear()
        model.use_engine_path(precision, path)
        first, second = model.encode(a[None], precision=precision), model.encode(b[None], precision=precision)
        return flow, model.pair(first, second, K[None].float(), precision=precision).pose[0].double()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, type=Path, help="the shared data folder")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    model = load_cuvo("cuvo_synthetic").eval()
    paths = [c for c in candidates("bf16") if c.precision == "bf16"]
    reference = EnginePath("plain fp32", "fp32", False)
    pairs = real_pairs(args.data)
    result = {"paths": [c.name for c in paths], "flow": {}, "pose": {}, "ate": {}}
    for size in SIZES:
        key = f"{size[0]}x{size[1]}"
        changes = {c.name: [] for c in paths}
        pose_changes = {c.name: [] for c in paths}
        for source, items in pairs.items():
            for a, b, K in items:
                ta, k = prepare_frame(a, K, size, paper_view(size))
                tb, _ = prepare_frame(b, K, size, paper_view(size))
                at_model_size = size == tuple(model.config.image_size)
                ref_flow, ref_pose = through(model, reference, ta, tb, k if at_model_size else None)
                for c in paths:
                    flow, pose = through(model, c, ta, tb, k if at_model_size else None)
                    changes[c.name].append((flow - ref_flow).norm(dim=1).flatten().double())
                    if pose is not None:
                        pose_changes[c.name].append(float((pose - ref_pose).norm() / ref_pose.norm()))
            print(f"{key}: {source} done", flush=True)
        result["flow"][key] = {}
        for name, parts in changes.items():
            epe = torch.cat(parts)
            result["flow"][key][name] = {"mean_px": float(epe.mean()), "p99_px": float(torch.quantile(epe.float(), 0.99)),
                                         "pairs": len(parts)}
        if any(pose_changes.values()):
            result["pose"][key] = {n: {"mean_rel": float(np.mean(v)), "max_rel": float(np.max(v))}
                                   for n, v in pose_changes.items()}
    # ATE on the KITTI clip at the bundled size
    from cuvo.trajectory.protocols import evaluate_pair
    from cuvo.vo.runner import VORunner

    clip = load_clip(args.data / "kitti_odom_06_clip")

    def ate(precision, path=None):
        model.engine_paths.clear()
        if path is not None:
            model.use_engine_path(precision, path)
        runner = VORunner(model, intrinsics=clip.intrinsics, scale="unit", precision=precision)
        traj = runner.run(zip(clip.timestamps, clip.frames)).trajectory
        return evaluate_pair(traj, clip.gt, protocol="tartanvo", gt_scale="per-frame", match="index").ate.rmse

    base = ate("fp32", reference)
    result["ate"] = {"fp32": base}
    for c in paths:
        value = ate("bf16", c)
        result["ate"][c.name] = value
        result["ate"][c.name + " (relative change)"] = (value - base) / base
    model.engine_paths.clear()
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
