"""`cuvo run`: monocular frames (image folder, video, ROS bag, or DATASET:SEQUENCE) -> trajectory, uncertainty, plot.

Writes into `--out`: `trajectory.txt` (TUM or KITTI, one line per frame, flushed as it goes, so an interrupted
run keeps what it did), `uncertainty.txt`, `run.json` and `trajectory.png`. See docs/runner.md.

Many inputs in one call (the model loads once): `--input` repeated or a quoted glob, `--dataset kitti --root R
--sequences 00-10`, or `--preset table1 --root R` (a paper table, `cuvo.report.presets`). Each sequence then
writes `OUT/<sequence>/` (OUT = `--out`, default `cuvo-out`, `cuvo-out/<preset>` for a preset), the layout
`cuvo report tables` and `cuvo eval --est-dir` read, and a summary table follows when ground truth is known.
"""

from __future__ import annotations

from cuvo.cli.argtypes import nonneg_int, parse_size, positive_float, positive_int
from cuvo.cli.model_args import add_flow_arguments, add_model_arguments, build_model, flow_options
from cuvo.cli.run_args import DEFAULT_OUT, run_options
from cuvo.service.options import EXPORT_FORMATS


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


def run(args) -> int:
    from cuvo.cli import run_many

    flow_options(args)  # a bad --flow combination fails before any input is opened
    if run_many.is_multi(args):
        return run_many.run_many(args, run_single)
    return run_single(args, run_many.single_input(args))


def run_single(args, spec: str, out: str | None = None, model=None) -> int:
    """One input -> its output folder; `model` (when given) is used instead of loading the weights."""
    from cuvo.service.run import run_vo

    run_vo(run_options(args, spec, out), model if model is not None else (lambda: build_model(args)), echo=print)
    return 0
