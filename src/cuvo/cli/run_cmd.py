"""`cuvo run`: monocular frames (image folder, video, ROS bag, or DATASET:SEQUENCE) -> trajectory, uncertainty, plot.

Writes into `--out`: `trajectory.txt` (TUM or KITTI, one line per frame, flushed as it goes, so an interrupted
run keeps what it did), `uncertainty.txt`, `run.json` and `trajectory.png`. See docs/runner.md.

Many inputs in one call (the model loads once): `--input` repeated or a quoted glob, `--dataset kitti --root R
--sequences 00-10`, or `--preset table1 --root R` (a paper table, `cuvo.report.presets`). Each sequence then
writes `OUT/<sequence>/` (OUT = `--out`, default `cuvo-out`, `cuvo-out/<preset>` for a preset), the layout
`cuvo report tables` and `cuvo eval --est-dir` read, and a summary table follows when ground truth is known.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cuvo.cli.argtypes import nonneg_int, parse_size, positive_float, positive_int
from cuvo.cli.model_args import add_flow_arguments, add_model_arguments, build_model, flow_options
from cuvo.errors import UserError

DEFAULT_OUT = "cuvo-out"
PLOT_NAME = "trajectory.png"
EXPORT_FORMATS = ("colmap", "nerfstudio")
"""`--export` formats; each writes the folder of its name in the run's output folder."""
OPEN_ARGS = ("input", "intrinsics", "camera", "fps", "timestamps", "gt", "gt_format", "root", "skip_bad", "max_frames",
             "topic")
"""The options that say how the input was opened (kept in run.json so reports can reopen it)."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run monocular VO on an image folder, a video or a dataset sequence",
        description=(
            "Run CUVO on monocular frames and write the camera trajectory (TUM or KITTI), the per-frame "
            "uncertainty, run.json and a plot. The trajectory is written frame by frame, so an interrupted run "
            "keeps every pose it computed. Monocular translation is up to scale: see --scale."
        ),
    )
    p.add_argument("--input", action="append", default=None, metavar="DIR|VIDEO|BAG|DATASET:SEQUENCE",
                   help="an image folder, a video file, a ROS 1/2 bag (with --topic), or e.g. kitti:06 / tum:rgbd_dataset_freiburg1_desk "
                        "(dataset root from --root, the config or CUVO_DATA_ROOT); repeat it, or give a quoted "
                        "glob, for many inputs")
    from cuvo.cli import run_many

    run_many.add_arguments(p)
    cam = p.add_mutually_exclusive_group()
    cam.add_argument("--intrinsics", metavar="FX,FY,CX,CY", default=None,
                     help="pinhole intrinsics of the input frames, in pixels (optionally followed by k1,k2,p1,p2[,k3])")
    cam.add_argument("--camera", metavar="FILE", default=None, help="intrinsics file (YAML/JSON/text, EuRoC sensor.yaml)")
    add_model_arguments(p)
    add_flow_arguments(p)
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"output folder (default: {DEFAULT_OUT}/<sequence>); with many inputs, the folder that gets "
                        "one <sequence>/ folder per input. A non-empty folder is refused unless --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty --out: replace the files of an earlier run, keep all others")
    p.add_argument("--format", choices=("tum", "kitti"), default="tum", help="trajectory file format (default: tum)")
    p.add_argument("--scale", default="unit", metavar="unit|raw|fixed:S|gt",
                   help="scale of each monocular step: unit length (default), as predicted (raw), S metres "
                        "(fixed:S), or the ground-truth step length (gt, TartanVO's protocol; needs ground truth)")
    p.add_argument("--gt", default=None, metavar="FILE", help="ground-truth trajectory (for --scale gt and the plot)")
    p.add_argument("--gt-format", default=None, help="format of --gt (default: guessed)")
    p.add_argument("--root", default=None, metavar="DIR", help="dataset root for DATASET:SEQUENCE inputs")
    p.add_argument("--fps", type=positive_float, default=None, help="frame rate of an image folder (t = index / fps)")
    p.add_argument("--timestamps", default=None, metavar="FILE", help="timestamps file of an image folder (one per frame)")
    p.add_argument("--max-frames", type=positive_int, default=None, metavar="N", help="stop after N frames")
    p.add_argument("--skip-bad", action="store_true", help="leave out frames that do not decode (default: stop with an error)")
    p.add_argument("--size", type=parse_size, default=None, metavar="HxW",
                   help="network input size (default: the size the weights were trained at; frames are cropped to the "
                        "paper's 448x640 field of view and resized to it)")
    p.add_argument("--batch-size", type=positive_int, default=None,
                   help="pairs per batch in sequence mode (default 1 on the CPU, 8 on CUDA)")
    p.add_argument("--flow-iters", type=nonneg_int, default=None, metavar="N", help="SEA-RAFT iterations (default: model's)")
    p.add_argument("--topic", default=None, metavar="TOPIC",
                   help="image topic of a ROS 1 / ROS 2 bag --input (default: its only image topic)")
    p.add_argument("--export", action="append", choices=EXPORT_FORMATS, default=None,
                   help="also write the camera and poses for COLMAP (<out>/colmap/sparse/0) or nerfstudio "
                        "(<out>/nerfstudio/transforms.json); frames that are not image files are written as PNGs "
                        "beside them (repeatable)")
    p.add_argument("--no-plot", action="store_true", help="do not write trajectory.png")
    p.add_argument("--fsync", action="store_true", help="fsync the files after every frame (survives power loss)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    viz = p.add_argument_group("live viewer (needs cuvo[viz]; see docs/viewer.md)")
    viz.add_argument("--viz", action="store_true",
                     help="serve a web page showing the path, frusta, frame, flow and uncertainty as they are estimated")
    viz.add_argument("--viz-port", type=positive_int, default=8080, metavar="PORT",
                     help="port of the page on 127.0.0.1 (default: %(default)s; the next free one if busy)")
    viz.add_argument("--viz-record", default=None, metavar="FILE.html|FILE.viser",
                     help="also record the 3D view: .html plays back in any browser, .viser is viser's file")
    viz.add_argument("--viz-wait", action="store_true", help="keep serving the page after the run until Ctrl+C")
    p.set_defaults(func=run)


# -- inputs --------------------------------------------------------------------------------------------


def _camera_option(args):
    from cuvo.data.cameras import parse_intrinsics, read_intrinsics_file

    if args.intrinsics is not None:
        try:
            return parse_intrinsics(args.intrinsics)
        except UserError as exc:
            raise UserError(f"--intrinsics: {str(exc).removeprefix('intrinsics ')}") from None
    if args.camera is not None:
        return read_intrinsics_file(args.camera)
    return None


def open_input(args):
    """The `FrameSequence` for --input (folder, video, or DATASET:SEQUENCE)."""
    from cuvo.data import registry

    from cuvo.data import rosbag

    spec = str(args.input)
    path = Path(spec)
    camera = _camera_option(args)
    topic = getattr(args, "topic", None)
    if rosbag.is_bag(path):
        return rosbag.open_sequence(path, camera=camera, topic=topic, max_frames=args.max_frames)
    if topic is not None:
        raise UserError(f"--topic applies to ROS bags; --input {spec} is not one (.bag, or a folder with metadata.yaml)")
    if path.is_dir():
        from cuvo.data import folder

        return folder.open_sequence(path, camera=camera, fps=args.fps, timestamps=args.timestamps,
                                    ground_truth=args.gt, ground_truth_format=args.gt_format, skip_bad=args.skip_bad)
    if path.is_file():
        import os

        from cuvo.data import video

        # FFmpeg prints its own diagnostics ("moov atom not found") on stderr; our error says it in one line
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

        if args.timestamps is not None:
            raise UserError("--timestamps applies to image folders; a video has its own frame times (or use --fps)")
        return video.open_sequence(path, camera=camera, fps=args.fps, max_frames=args.max_frames,
                                   skip_bad=args.skip_bad)
    if ":" in spec:
        dataset, _, sequence = spec.partition(":")
        if dataset.lower() in registry.ADAPTERS or dataset.lower() in registry.ALIASES:
            from cuvo.data.roots import dataset_root

            options = {}
            if args.skip_bad:
                options["skip_bad"] = True
            if camera is not None:
                raise UserError("--intrinsics/--camera do not apply to a dataset sequence (it has its own calibration)")
            root = dataset_root(registry.get_adapter(dataset).NAME, args.root)
            return registry.open_sequence(dataset, root, sequence or None, **options)
    raise UserError(f"--input {spec}: no such folder or file, and not DATASET:SEQUENCE "
                    f"(datasets: {', '.join(registry.dataset_names())})")


def _ground_truth(args, sequence):
    """The ground truth as a Trajectory: --gt FILE, or the dataset's own; None without."""
    if args.gt is not None and sequence.poses is None:
        from cuvo.trajectory.protocols import load_trajectory

        return load_trajectory(args.gt, args.gt_format)[0]
    return sequence.ground_truth if sequence.has_ground_truth else None


def _frame_aligned_gt(sequence, gt, n_frames: int):
    """(N,4,4) ground-truth poses for the first `n_frames` frames (needed by --scale gt)."""
    import numpy as np

    if sequence.poses is not None:
        poses = sequence.poses[:n_frames]
        if not np.isfinite(poses).all():
            raise UserError("--scale gt: some frames have no ground-truth pose")
        return poses
    if gt is None or len(gt) < n_frames:
        have = 0 if gt is None else len(gt)
        raise UserError(f"--scale gt needs one ground-truth pose per frame ({n_frames} frames, {have} poses); pass --gt")
    return np.asarray(gt.T_w_c)[:n_frames]


# -- run -------------------------------------------------------------------------------------------


def _run_owned() -> tuple[str, ...]:
    from cuvo.vo.writer import RUN_FILES

    return (*RUN_FILES, PLOT_NAME, *EXPORT_FORMATS)  # --export writes one folder per format


def run(args) -> int:
    from cuvo.cli import run_many

    flow_options(args)  # a bad --flow combination fails before any input is opened
    if run_many.is_multi(args):
        return run_many.run_many(args, run_single)
    args.input = run_many.single_input(args)
    return run_single(args)


def run_single(args) -> int:
    """One input (`args.input` a string) -> its output folder; `args.loaded_model` (when set) is used instead of
    loading the weights again."""
    from cuvo.models.flow.accelerate import describe_precision
    from cuvo.vo.runner import VORunner
    from cuvo.vo.scale import parse_scale
    from cuvo.output_folder import prepare_output_dir
    from cuvo.vo.writer import RunWriter

    sequence = open_input(args)
    n_frames = len(sequence) if args.max_frames is None else min(len(sequence), args.max_frames)
    if n_frames < 2:
        raise UserError(f"--input {args.input}: {n_frames} frame(s); VO needs at least 2")
    out_dir = Path(args.out) if args.out else Path(DEFAULT_OUT) / sequence_folder_name(sequence, args.input)
    flow = flow_options(args)
    prepare_output_dir(out_dir, _run_owned(), args.overwrite, "cuvo run")  # fail before loading the model
    if args.viz_record is not None:
        from cuvo.viz.viewer import check_record_path

        check_record_path(args.viz_record)
    gt = _ground_truth(args, sequence)
    scale_spec = args.scale
    scale = parse_scale(scale_spec, _frame_aligned_gt(sequence, gt, n_frames)
                        if str(scale_spec).strip().lower() in ("gt", "ground-truth", "gt-scale") else None)

    model = args.loaded_model if getattr(args, "loaded_model", None) is not None else build_model(args)
    size = args.size or tuple(getattr(model, "weights_info", {}).get("network_size") or model.config.image_size)
    runner = VORunner(model, intrinsics=sequence.intrinsics, scale=scale, device=args.device, size=size,
                      batch_size=args.batch_size, flow_iters=args.flow_iters, precision=args.precision,
                      refine=bool(getattr(args, "refine", False)), **flow)
    print(describe_precision(args.precision, runner.precision, runner.device))
    metadata = {
        "command": "cuvo run",
        "input": str(args.input),
        "dataset": sequence.dataset,
        "sequence": sequence.name,
        "intrinsics": [float(v) for v in sequence.intrinsics],
        "image_size": list(sequence.image_size),
        "network_size": list(runner.size),
        "view": list(runner.view),
        "scale": scale.describe(),
        "weights": getattr(model, "weights_info", {"source": str(args.weights)}),
        "variant": model.config.variant,
        "flow": runner.flow,
        "dis_preset": runner.dis_preset if runner.flow == "dis" else None,
        "flow_iters": runner.flow_iters if runner.flow == "model" else None,
        "device": str(runner.device),
        "precision": runner.precision,
        "refine": runner.refine is not None,
        "batch_size": runner.batch_size,
        "timestamps": sequence.meta.get("timestamps"),
        "ground_truth": str(args.gt) if args.gt else (str(sequence.ground_truth_path)
                                                      if getattr(sequence, "ground_truth_path", None) else None),
        "open_args": {k: _absolute(getattr(args, k)) for k in OPEN_ARGS},
    }
    feed = _viz_feed(args, sequence, gt) if args.viz or args.viz_record or args.viz_wait else None
    progress = _progress(n_frames, args.no_progress)
    with RunWriter(out_dir, fmt=args.format, metadata=metadata, fsync=args.fsync) as writer:
        writer.incomplete = sequence.meta.get("incomplete")
        try:
            if feed is None:
                result = runner.run(sequence.frames(), writer=writer, progress=progress.update,
                                    max_frames=args.max_frames)
            else:
                result = runner.run(feed.frames(sequence.frames()), writer=feed.writer(writer),
                                    progress=progress.update, max_frames=args.max_frames, on_output=feed.on_output)
        except BaseException:
            if feed is not None:
                feed.close()  # the recording of what was shown; no --viz-wait after a failed run
            raise
        finally:
            progress.close()
        writer.metadata.update(seconds=round(result.seconds, 3), model_seconds=round(result.model_seconds, 3),
                               fps=round(result.frames / result.seconds, 4) if result.seconds > 0 else None)
    if feed is not None:
        recording = feed.close(wait=args.viz_wait)
        if recording is not None:
            print(f"viewer recording -> {recording}")

    print(f"{result.frames} poses -> {writer.trajectory_path} ({args.format}), uncertainty -> "
          f"{writer.uncertainty_path}, {result.seconds:.1f} s ({result.frames / max(result.seconds, 1e-9):.2f} frames/s)")
    est = result.trajectory
    if gt is not None:
        try:
            from cuvo.report.figures import align_to_ground_truth

            _, _, rmse = align_to_ground_truth(est, gt, "sim3")
            print(f"ATE (sim3, {len(est)} poses) against the ground truth: {rmse:.4f} m")
        except UserError as exc:
            print(f"no ATE: {exc}", file=sys.stderr)
    for fmt in args.export or ():
        print(f"{fmt} -> {export_run(sequence, est, out_dir, fmt)}")
    if not args.no_plot:
        from cuvo.report.figures import plot_trajectories

        plot_path = out_dir / PLOT_NAME
        try:
            plot_trajectories(plot_path, {"CUVO": est}, gt, protocol="sim3",
                              title=f"{sequence.name}: {len(est)} poses, scale {scale.describe()}"
                                    + (" (aligned sim3 to ground truth)" if gt is not None else ""))
        except UserError as exc:
            if gt is None:
                raise
            print(f"plot without ground truth ({exc})", file=sys.stderr)
            plot_trajectories(plot_path, {"CUVO": est}, None)
        print(f"plot -> {plot_path}")
    return 0


def _viz_feed(args, sequence, gt):
    """The live viewer for --viz (imported only then: viser is an optional extra)."""
    from cuvo.viz.feed import RunFeed
    from cuvo.viz.viewer import LiveViewer

    viewer = LiveViewer(port=args.viz_port, record=args.viz_record, title=f"cuvo run: {sequence.name}")
    viewer.set_camera(sequence.intrinsics, sequence.image_size)  # the frusta show whole frames
    print(f"viewer: {viewer.url}", file=sys.stderr, flush=True)
    return RunFeed(viewer, gt, sequence.poses)


def export_run(sequence, trajectory, out_dir: Path, fmt: str) -> Path:
    """`--export FMT`: the run's poses for COLMAP / nerfstudio in `out_dir/FMT`, with the frames as PNGs in
    `out_dir/FMT/images` when they are not image files already."""
    from cuvo.data.sequence import ImageFiles
    from cuvo.vo.export_formats import export_poses

    n = len(trajectory)
    folder = out_dir / fmt
    if isinstance(sequence.source, ImageFiles) and sequence.undistorter is None:
        paths = [p.resolve() for p in sequence.source.paths[:n]]
    else:  # video, bag, or distorted files: the undistorted frames the poses belong to
        import cv2

        images = folder / "images"
        images.mkdir(parents=True, exist_ok=True)
        paths = []
        for k in range(n):
            path = images / f"frame_{k:06d}.png"
            if not cv2.imwrite(str(path), cv2.cvtColor(sequence.image(k), cv2.COLOR_RGB2BGR)):
                raise UserError(f"{path}: cannot write")
            paths.append(path)
    return export_poses(folder, fmt, trajectory.T_w_c, sequence.intrinsics, sequence.image_size, paths,
                        overwrite=True)  # the run's own output folder, as the trajectory files


def _absolute(value):
    """An option value that names an existing file or folder -> its absolute path (so run.json can be reused
    from another working directory); anything else unchanged."""
    if isinstance(value, str) and value and Path(value).exists():
        return str(Path(value).resolve())
    return value


def _safe_name(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name))
    return keep or "sequence"


CAMERA_FOLDERS = frozenset({"image_0", "image_1", "image_2", "image_3", "image_left", "image_right", "rgb", "images",
                            "image", "color", "colour", "left", "right", "cam0", "cam1", "data", "mav0", "frames"})
"""Folder names that name a camera or a frame list, not a sequence (KITTI's image_0, EuRoC's mav0/cam0/data)."""


def sequence_folder_name(sequence, spec) -> str:
    """The output folder name of a sequence: its name, or, when that is a camera folder such as KITTI's
    `image_0`, the first folder above the input that is not one (`sequences/06/image_0` -> `06`)."""
    name = str(sequence.name)
    path = Path(str(spec))
    if name.lower() in CAMERA_FOLDERS and path.exists():
        for parent in (path.resolve(), *path.resolve().parents):
            if parent.name and parent.name.lower() not in CAMERA_FOLDERS:
                name = parent.name
                break
    return _safe_name(name)


class _NoProgress:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, disabled: bool, label: str = "cuvo run"):
    if disabled:
        return _NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc=label, file=sys.stderr, dynamic_ncols=True)
