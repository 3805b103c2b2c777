"""`cuvo demo`: the whole pipeline on an embedded default, in a few minutes on a CPU.

1. generates a synthetic sequence (the built-in renderer, TartanAir-like camera, exact ground truth) and writes
   it as an image folder with its ground truth;
2. runs the bundled CUVO model on the folder through the run service, as `cuvo run` does;
3. prints the ATE under the `sim3` and `tartanvo` protocols (and tartanvo with per-frame ground-truth scale)
   next to a constant-velocity baseline and a classical ORB + essential-matrix VO;
4. writes the trajectory, a trajectory plot, an uncertainty figure and the per-frame uncertainty plot.

`--quick` is the reduced CI mode (fewer, smaller frames, 2 SEA-RAFT iterations).
"""

from __future__ import annotations

import sys
import time

from cuvo.errors import UserError

FULL = {"frames": 24, "render": (448, 640), "flow_iters": None}
QUICK = {"frames": 6, "render": (224, 320), "flow_iters": 2}
"""Rendered frame sizes; the network runs at the size the weights were trained at (the runner crops the paper's
field of view and resizes, see `cuvo.vo.frames.paper_view`)."""
OWNED = ("sequence", "cuvo", "constant_velocity.txt", "classical.txt", "trajectory.png", "uncertainty.png",
         "uncertainty_series.png")
"""What the demo writes at the top of --out (`--overwrite` replaces these and keeps everything else)."""


def register(subparsers) -> None:
    from cuvo.cli.argtypes import positive_int
    from cuvo.cli.model_args import add_model_arguments

    p = subparsers.add_parser(
        "demo",
        help="synthetic sequence -> bundled model -> ATE vs a constant-velocity baseline, plots",
        description=("Generate a synthetic sequence, run the bundled CUVO model on it, print the ATE under the "
                     "sim3 and tartanvo protocols next to a constant-velocity baseline and a classical VO, and "
                     "write the trajectory, a plot and an uncertainty figure."),
    )
    p.add_argument("--out", default="cuvo-demo", metavar="DIR",
                   help="output folder (default: %(default)s); refused when it holds anything, unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty --out: replace the files of an earlier demo, keep all others")
    p.add_argument("--quick", action="store_true", help="reduced mode for CI: 6 frames of 224x320, 2 flow iterations")
    p.add_argument("--frames", type=positive_int, default=None, help="number of frames (default 24, quick 6)")
    p.add_argument("--seed", type=int, default=5006,
                   help="seed of the synthetic world (default 5006: a 64-degree turn in a world that no bundled "
                        "training used)")
    p.add_argument("--style", default="driving",
                   help="camera motion: driving (default: what the bundled model was trained on), handheld, "
                        "rotation, hover")
    p.add_argument("--moving-objects", type=int, default=1, help="independently moving boxes (default 1)")
    add_model_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import json

    import cv2
    import numpy as np

    from cuvo.cli.model_args import build_model
    from cuvo.models.flow.accelerate import describe_precision
    from cuvo.models.provenance import network_size, weights_record
    from cuvo.output_folder import prepare_output_dir
    from cuvo.report.figures import pair_visuals, plot_trajectories, plot_uncertainty_map, plot_uncertainty_series
    from cuvo.service.options import RunOptions
    from cuvo.service.run import run_vo
    from cuvo.synthetic import SynthConfig, build_world
    from cuvo.trajectory.io import write_tum
    from cuvo.trajectory.protocols import evaluate_pair
    from cuvo.trajectory.trajectory import Trajectory
    from cuvo.vo.baselines import ClassicalVO, constant_velocity_trajectory
    from cuvo.vo.runner import check_network_size
    from cuvo.vo.writer import read_uncertainty

    start = time.perf_counter()
    mode = QUICK if args.quick else FULL
    frames = args.frames or mode["frames"]
    if frames < 3:
        raise UserError(f"--frames {frames}: the demo needs at least 3 frames")
    out = prepare_output_dir(args.out, OWNED, args.overwrite, "cuvo demo")
    model = build_model(args)  # refuses clearly when the bundled weights are missing or altered
    size = network_size(model)
    check_network_size(model, size)
    render = mode["render"]

    # 1. the synthetic sequence (TartanAir-like 90-degree camera), written next to the results
    config = SynthConfig(frames=frames, seed=args.seed, style=args.style, width=render[1], height=render[0],
                         moving_objects=args.moving_objects).validate()
    world = build_world(config)
    gt = Trajectory(world.timestamps, world.T_w_c)
    seq_dir = out / "sequence"
    (seq_dir / "image_left").mkdir(parents=True, exist_ok=True)
    write_tum(seq_dir / "groundtruth.txt", gt)
    (seq_dir / "synthetic.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    print(f"cuvo demo: {frames} synthetic frames {render[0]}x{render[1]} ({config.style}, seed {config.seed}), "
          f"network {size[0]}x{size[1]}, weights {weights_record(model).source or args.weights}, "
          f"device {args.device}")
    images = [world.render(i).image for i in range(frames)]
    for i, image in enumerate(images):
        cv2.imwrite(str(seq_dir / "image_left" / f"{i:06d}.png"), image[:, :, ::-1])

    # 2. CUVO on the written sequence, as `cuvo run` runs it
    options = RunOptions(input=str(seq_dir / "image_left"), intrinsics=tuple(float(v) for v in world.intrinsics),
                         fps=config.fps, ground_truth=str(seq_dir / "groundtruth.txt"),
                         name=f"synthetic_seed{config.seed}", size=size, flow_iters=mode["flow_iters"],
                         device=args.device, precision=args.precision, refine=args.refine, scale="unit",
                         out=out / "cuvo", overwrite=args.overwrite, plot=False, evaluate=False,
                         progress=not args.no_progress, command="cuvo demo")
    report = run_vo(options, model)
    print(describe_precision(args.precision, report.record["precision"], report.record["device"]))
    result, est = report.result, report.trajectory

    # 3. baselines and the ATE table
    baseline = constant_velocity_trajectory(gt.timestamps)
    classical = ClassicalVO(tuple(world.intrinsics)).run(zip(gt.timestamps, images))
    rows = {"CUVO": est, "constant velocity": baseline, "classical (ORB + E)": classical}
    columns = (("sim3", "none"), ("tartanvo", "none"), ("tartanvo", "per-frame"))
    print()
    print(f"ATE [m] on the synthetic sequence ({frames} frames, ground-truth path {gt.length_m:.2f} m):")
    header = f"{'method':<22}" + "".join(f"{(p if s == 'none' else p + ' + gt-scale'):>22}" for p, s in columns)
    print(header)
    ates = {}
    for name, traj in rows.items():
        values = []
        for protocol, gt_scale in columns:
            try:
                values.append(evaluate_pair(traj, gt, protocol=protocol, gt_scale=gt_scale, match="index").ate.rmse)
            except UserError:
                values.append(float("nan"))
        ates[name] = values
        print(f"{name:<22}" + "".join(f"{v:>22.4f}" for v in values))
    print("(sim3: Umeyama with scale; tartanvo: TartanVO's evaluator; gt-scale: each step rescaled to the "
          "ground-truth step length first, TartanVO's monocular protocol)")

    # 4. figures
    write_tum(out / "constant_velocity.txt", baseline)
    write_tum(out / "classical.txt", classical)
    plot = plot_trajectories(out / "trajectory.png", rows, gt, protocol="sim3",
                             title=f"synthetic {config.style} sequence: estimates aligned (sim3) to ground truth")
    k = frames // 2 - 1
    visuals = pair_visuals(model, images[k], images[k + 1], world.intrinsics, size, device=args.device)
    u_map = plot_uncertainty_map(out / "uncertainty.png", visuals, title=f"synthetic frame pair ({k}, {k + 1})")
    t, values = read_uncertainty(report.uncertainty_path)
    series = plot_uncertainty_series(out / "uncertainty_series.png", t, values)
    elapsed = time.perf_counter() - start
    print()
    print(f"trajectory -> {report.trajectory_path}; plots -> {plot}, {u_map}, {series}; "
          f"sequence -> {seq_dir}")
    print(f"done in {elapsed:.0f} s ({result.frames / max(result.model_seconds, 1e-9):.2f} frames/s in the model)")
    if not np.isfinite(ates["CUVO"]).all():
        print("warning: some ATE values could not be computed", file=sys.stderr)
    return 0
