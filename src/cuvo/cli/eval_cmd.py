"""`cuvo eval`: one estimated trajectory against its ground truth -> ATE / RPE / KITTI under a protocol.

The logic lives in `cuvo.trajectory.protocols` (`evaluate_files`, `format_table`) so that multi-sequence
reports can reuse it; this module only parses options and writes the outputs.
"""

from __future__ import annotations

import json
from pathlib import Path

from cuvo.cli.argtypes import finite_float, positive_int
from cuvo.errors import UserError


def register(subparsers) -> None:
    from cuvo.trajectory.io import FORMATS
    from cuvo.trajectory.metrics import KITTI_VARIANTS
    from cuvo.trajectory.protocols import FRAMES, GT_SCALES, PROTOCOLS, RPE_ANGLES

    p = subparsers.add_parser(
        "eval",
        help="evaluate an estimated trajectory against ground truth (ATE, RPE, KITTI)",
        description=(
            "Evaluate an estimated trajectory against its ground truth: ATE, RPE and (for ground truth of "
            "at least 100 m) the KITTI t_rel / r_rel, under a named protocol. See docs/evaluation.md."
        ),
    )
    p.add_argument("--est", required=True, metavar="FILE", help="estimated trajectory")
    p.add_argument("--gt", required=True, metavar="FILE", help="ground-truth trajectory")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="file format of the ground truth and (unless --est-format) the estimate; "
                        "default: guessed from the content")
    p.add_argument("--est-format", choices=FORMATS, default=None, help="file format of the estimate")
    p.add_argument("--est-times", metavar="FILE", default=None, help="KITTI times file of the estimate")
    p.add_argument("--gt-times", metavar="FILE", default=None, help="KITTI times file of the ground truth")
    p.add_argument("--protocol", choices=PROTOCOLS, default="sim3",
                   help="alignment/evaluation protocol (default: sim3 = Umeyama with scale, like evo -as)")
    p.add_argument("--gt-scale", choices=GT_SCALES, default="none",
                   help="per-frame: rescale each estimated step to the ground-truth step length first")
    p.add_argument("--max-diff", type=finite_float, default=0.01, metavar="SECONDS",
                   help="max. timestamp difference for association (default 0.01, as evo)")
    p.add_argument("--offset", type=finite_float, default=0.0, metavar="SECONDS",
                   help="time offset added to the estimate's timestamps")
    p.add_argument("--rpe-delta", type=positive_int, default=None, metavar="N",
                   help="RPE frame delta (default 1; under --protocol tartanvo: TartanVO's all-pairs RPE)")
    p.add_argument("--rpe-angle", choices=RPE_ANGLES, default=None,
                   help="RPE rotation angle: log (evo, default) or trace (arccos, kitti-odom-eval/TUM scripts)")
    p.add_argument("--kitti", choices=KITTI_VARIANTS, default=None,
                   help="KITTI metric variant (default: tartanvo under --protocol tartanvo, else devkit)")
    p.add_argument("--frame", choices=FRAMES, default=None,
                   help="world: evaluate in the ground truth's world frame; first: re-express both trajectories "
                        "relative to their first matched pose first, as kitti-odom-eval "
                        "(default: first for the origin protocols, else world)")
    p.add_argument("--json", metavar="OUT", default=None, help="write the result as JSON")
    p.add_argument("--plot", metavar="OUT.png", default=None, help="write a plot (top view + error over time)")
    p.set_defaults(func=run)


def run(args) -> int:
    from cuvo.trajectory.protocols import evaluate_files, format_table

    if args.max_diff < 0:
        raise UserError(f"--max-diff must be >= 0, got {args.max_diff}")
    result = evaluate_files(
        args.est,
        args.gt,
        fmt=args.format,
        est_fmt=args.est_format,
        est_times=args.est_times,
        gt_times=args.gt_times,
        protocol=args.protocol,
        gt_scale=args.gt_scale,
        max_diff=args.max_diff,
        offset=args.offset,
        rpe_delta=args.rpe_delta,
        rpe_angle=args.rpe_angle,
        kitti=args.kitti,
        frame=args.frame,
    )
    print(format_table(result, est_name=args.est, gt_name=args.gt))
    if args.json:
        write_json(args.json, result.to_dict())
        print(f"wrote {args.json}")
    if args.plot:
        from cuvo.report.trajectory_plot import plot_evaluation

        plot_evaluation(result, args.plot)
        print(f"wrote {args.plot}")
    return 0


def write_json(path, record: dict) -> None:
    out = Path(path)
    try:
        out.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{out}: cannot write JSON: {exc.strerror or exc}") from None
