"""The arguments of `cuvo run` as the run service's `RunOptions` (shared by one input and many)."""

from __future__ import annotations

from cuvo.cli.model_args import flow_options

DEFAULT_OUT = "cuvo-out"
"""The parent of the output folders when `--out` is not given."""


def run_options(args, spec: str, out: str | None = None):
    """`RunOptions` of one input `spec` from the arguments (`out`: its folder, default `--out` or
    `cuvo-out/<sequence>`)."""
    from cuvo.service.options import RunOptions, ViewerOptions

    viewer = (ViewerOptions(port=args.viz_port, record=args.viz_record, wait=args.viz_wait)
              if args.viz or args.viz_record or args.viz_wait else None)
    return RunOptions(
        input=spec, intrinsics=args.intrinsics, camera_file=args.camera, fps=args.fps, timestamps=args.timestamps,
        topic=args.topic, root=args.root, skip_bad=args.skip_bad, max_frames=args.max_frames, ground_truth=args.gt,
        ground_truth_format=args.gt_format, size=args.size, batch_size=args.batch_size, flow_iters=args.flow_iters,
        device=args.device, precision=args.precision, refine=args.refine, scale=args.scale,
        out=out or args.out or f"{DEFAULT_OUT}/{{sequence}}", overwrite=args.overwrite, format=args.format,
        fsync=args.fsync, export=tuple(args.export or ()), plot=not args.no_plot, progress=not args.no_progress,
        viewer=viewer, **flow_options(args))
