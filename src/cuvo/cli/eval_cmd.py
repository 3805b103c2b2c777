"""`cuvo eval`: one estimated trajectory against its ground truth (or a folder of them against a folder of
ground truth) -> ATE / RPE / KITTI under a protocol.

The logic lives in `cuvo.trajectory` (`protocols.evaluate_files`, `format_table`, `pairing`, `sequences`,
`evo_results`) so that multi-sequence reports can reuse it; this module only parses options, checks the
output paths before any work and writes the outputs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from cuvo.cli.argtypes import finite_float, positive_float, positive_int
from cuvo.errors import UserError

#: file types `--plot` can write (matplotlib infers the type from the suffix)
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def register(subparsers) -> None:
    from cuvo.trajectory.io import FORMATS
    from cuvo.trajectory.metrics import KITTI_VARIANTS
    from cuvo.trajectory.protocols import FRAMES, GT_SCALES, PROTOCOLS, RPE_ANGLES, RPE_UNITS

    p = subparsers.add_parser(
        "eval",
        help="evaluate an estimated trajectory against ground truth (ATE, RPE, KITTI)",
        description=(
            "Evaluate an estimated trajectory against its ground truth: ATE, RPE and (for ground truth of "
            "at least 100 m) the KITTI t_rel / r_rel, under a named protocol. See docs/evaluation.md."
        ),
    )
    p.add_argument("--est", metavar="FILE", default=None, help="estimated trajectory")
    p.add_argument("--gt", metavar="FILE", default=None, help="ground-truth trajectory")
    p.add_argument("--est-dir", metavar="DIR", default=None,
                   help="folder of estimates, paired with --gt-dir's files by sequence name (instead of --est/--gt)")
    p.add_argument("--gt-dir", metavar="DIR", default=None, help="folder of ground-truth files (with --est-dir)")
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
    p.add_argument("--rpe-delta", type=positive_float, default=None, metavar="N",
                   help="RPE delta in --rpe-unit (default 1 frame; under --protocol tartanvo: TartanVO's "
                        "all-pairs RPE)")
    p.add_argument("--rpe-unit", choices=RPE_UNITS, default="frames",
                   help="frames (default) or m: pairs by travelled distance along the estimate, as evo's "
                        "--delta_unit m")
    p.add_argument("--n-to-align", type=positive_int, default=None, metavar="N",
                   help="se3/sim3: fit the alignment on the first N matched poses only (evo --n_to_align)")
    p.add_argument("--allow-degenerate", action="store_true",
                   help="evaluate even when the aligned positions lie on a line (the result is marked "
                        "degenerate); refused by default, as evo")
    p.add_argument("--rpe-angle", choices=RPE_ANGLES, default=None,
                   help="RPE rotation angle: log (evo, default) or trace (arccos, kitti-odom-eval/TUM scripts)")
    p.add_argument("--kitti", choices=KITTI_VARIANTS, default=None,
                   help="KITTI metric variant (default: tartanvo under --protocol tartanvo, else devkit)")
    p.add_argument("--frame", choices=FRAMES, default=None,
                   help="world: evaluate in the ground truth's world frame; first: re-express both trajectories "
                        "relative to their first matched pose first, as kitti-odom-eval "
                        "(default: first for the origin protocols, else world)")
    p.add_argument("--json", metavar="OUT", default=None, help="write the result as JSON")
    p.add_argument("--plot", metavar="OUT.png", default=None,
                   help="write a plot (top view + error over time; .png, .pdf or .svg)")
    p.add_argument("--save-results", metavar="OUT.zip", default=None,
                   help="write the ATE as an evo result zip (evo_res reads it)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing --json / --plot / --save-results files (by default they are kept and "
                        "the command stops)")
    p.set_defaults(func=run)


def check_outputs(args) -> None:
    """Refuse output paths that cannot be written, before any work (one line each)."""
    for flag, value in (("--json", args.json), ("--plot", args.plot), ("--save-results", args.save_results)):
        if value is None:
            continue
        out = Path(value)
        if out.is_dir():
            raise UserError(f"{flag} {out}: is a folder; give a file name")
        if not out.parent.is_dir():
            raise UserError(f"{flag} {out}: folder {out.parent} does not exist")
        if out.exists() and not getattr(args, "overwrite", False):
            raise UserError(f"{flag} {out}: file exists; pass --overwrite to replace it, or choose another name")
    if args.plot is not None and Path(args.plot).suffix.lower() not in PLOT_SUFFIXES:
        raise UserError(f"--plot {args.plot}: the file type must be one of {', '.join(PLOT_SUFFIXES)}")
    if args.save_results is not None:
        out = Path(args.save_results)
        if out.suffix.lower() != ".zip":
            raise UserError(f"--save-results {out}: must be a .zip file (evo's result format)")


def _options(args) -> dict:
    return dict(
        protocol=args.protocol,
        gt_scale=args.gt_scale,
        max_diff=args.max_diff,
        offset=args.offset,
        rpe_delta=args.rpe_delta,
        rpe_unit=args.rpe_unit,
        rpe_angle=args.rpe_angle,
        kitti=args.kitti,
        frame=args.frame,
        n_to_align=args.n_to_align,
        allow_degenerate=args.allow_degenerate,
    )


def _warn(note: str) -> None:
    print(f"cuvo eval: warning: {note}", file=sys.stderr)


def run(args) -> int:
    if args.max_diff < 0:
        raise UserError(f"--max-diff must be >= 0, got {args.max_diff}")
    single = args.est is not None or args.gt is not None
    multi = args.est_dir is not None or args.gt_dir is not None
    if single == multi:
        raise UserError("give either --est FILE and --gt FILE, or --est-dir DIR and --gt-dir DIR")
    if single and (args.est is None or args.gt is None):
        raise UserError("--est and --gt go together: give both")
    if multi and (args.est_dir is None or args.gt_dir is None):
        raise UserError("--est-dir and --gt-dir go together: give both")
    check_outputs(args)
    from cuvo.trajectory.align import DegenerateAlignmentError

    try:
        return _run_directories(args) if multi else _run_single(args)
    except DegenerateAlignmentError as exc:
        raise UserError(f"{exc}; --allow-degenerate evaluates anyway (the result is marked degenerate)") from None


def _run_single(args) -> int:
    from cuvo.trajectory.protocols import evaluate_files, format_table

    result = evaluate_files(args.est, args.gt, fmt=args.format, est_fmt=args.est_format,
                            est_times=args.est_times, gt_times=args.gt_times, **_options(args))
    for note in result.notes:
        _warn(note)
    if result.alignment_warning and not result.degenerate:  # a degenerate fit is refused or allowed above
        _warn(result.alignment_warning)
    print(format_table(result, est_name=args.est, gt_name=args.gt))
    if args.json:
        write_json(args.json, result.to_dict())
        print(f"wrote {args.json}")
    if args.plot:
        from cuvo.report.trajectory_plot import plot_evaluation

        written = plot_evaluation(result, args.plot)
        print(f"wrote {written}")
    if args.save_results:
        from cuvo.trajectory.evo_results import write_evo_results

        timed = result.match == "time"  # files without time were matched pose by pose
        written = write_evo_results(args.save_results, result, est_name=args.est, gt_name=args.gt, timed=timed)
        print(f"wrote {written}")
    return 0


def _run_directories(args) -> int:
    from cuvo.trajectory.pairing import pair_directories
    from cuvo.trajectory.sequences import evaluate_sequences, format_sequences_table

    if args.plot or args.save_results:
        raise UserError("--plot and --save-results take one sequence (--est/--gt), not --est-dir/--gt-dir")
    if args.est_times or args.gt_times:
        raise UserError("--est-times/--gt-times take one sequence (--est/--gt), not --est-dir/--gt-dir")
    pairing = pair_directories(args.est_dir, args.gt_dir)

    def progress(i, n, name):
        print(f"[{i + 1}/{n}] {name}", file=sys.stderr, flush=True)

    seq = evaluate_sequences(pairing.pairs, fmt=args.format, est_fmt=args.est_format, progress=progress,
                             unmatched_gt=pairing.unmatched_gt, **_options(args))
    for name, result in zip(seq.names, seq.results):
        for note in result.notes:
            _warn(note)
        if result.alignment_warning and not result.degenerate:
            _warn(f"{name}: {result.alignment_warning}")
    r0 = seq.results[0]
    print(f"protocol: {r0.protocol}, gt-scale: {r0.gt_scale}; {len(seq.names)} sequences of {args.est_dir} "
          f"against {args.gt_dir}")
    print(format_sequences_table(seq))
    if seq.unmatched_gt:
        print(f"ground truth without an estimate (not evaluated): {', '.join(seq.unmatched_gt)}")
    if args.json:
        write_json(args.json, seq.to_dict())
        print(f"wrote {args.json}")
    return 0


def write_json(path, record: dict) -> None:
    out = Path(path)
    try:
        out.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{out}: cannot write JSON: {exc.strerror or exc}") from None
