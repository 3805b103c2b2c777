"""The run service: one input, one model -> the run's files and a `RunReport`.

    from cuvo.service.options import RunOptions
    from cuvo.service.run import run_vo

    report = run_vo(RunOptions("frames/", intrinsics="718.9,718.9,607.2,185.2", out="out/"), model, echo=print)
    report.trajectory, report.ate, report.record      # Trajectory, sim3 ATE or None, what run.json holds

The steps, in order: open the input (`cuvo.data.sources.open_source`), check the output folder, load the model
(when given a loader), build the runner (`runner_for`, the one place that builds a `VORunner`), run it (frames
written one by one, with the live viewer when asked), write run.json (`cuvo.service.record.run_record`), then
the after-run steps (`cuvo.service.after_run`: ATE, export, plot). `cuvo run`, `cuvo demo`, `cuvo report` and
`cuvo.VO` are fronts that fill `RunOptions`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from torch import nn

from cuvo.service import after_run
from cuvo.service.inputs import (frame_aligned_ground_truth, frame_count, ground_truth_of, open_input,
                                 sequence_folder_name)
from cuvo.service.options import EXPORT_FORMATS, PLOT_NAME, RunOptions
from cuvo.service.record import run_record


def run_owned() -> tuple[str, ...]:
    """What a run writes at the top of its output folder (`overwrite` replaces these, keeps the rest)."""
    from cuvo.vo.writer import RUN_FILES

    return (*RUN_FILES, PLOT_NAME, *EXPORT_FORMATS)  # `export` writes one folder per format


@dataclass
class RunReport:
    """What `run_vo` did."""

    sequence: object
    """The input (`FrameSequence`)."""
    result: object
    """`cuvo.vo.runner.SequenceResult`: the trajectory, the pair estimates, the timings."""
    ground_truth: object
    """The ground truth (`Trajectory`) when the input has one, else None."""
    record: dict
    """The run's description (run.json without the file keys that `RunWriter` adds)."""
    out_dir: Path | None = None
    """The output folder; None when nothing was written."""
    ate: float | None = None
    """ATE rmse (m) under sim3 against the ground truth, when `evaluate` and it could be computed."""
    plot: Path | None = None
    """The plot, when written."""
    exports: dict | None = None
    """{format: path} of the exports written."""

    @property
    def trajectory(self):
        return self.result.trajectory

    @property
    def trajectory_path(self) -> Path | None:
        return None if self.out_dir is None else self.out_dir / "trajectory.txt"

    @property
    def uncertainty_path(self) -> Path | None:
        return None if self.out_dir is None else self.out_dir / "uncertainty.txt"


def runner_for(model, options: RunOptions, intrinsics=None, scale=None):
    """The `VORunner` of `options` for `model`: `intrinsics` (fx, fy, cx, cy) of the frames, `scale` a
    `ScalePolicy` (default: `options.scale`, which then must not need ground truth)."""
    from cuvo.vo.flow_source import flow_source
    from cuvo.vo.runner import VORunner

    return VORunner(model, intrinsics=intrinsics, scale=options.scale if scale is None else scale,
                    device=options.device, size=options.size, batch_size=options.batch_size,
                    flow_iters=options.flow_iters, precision=options.precision, refine=bool(options.refine),
                    flow=flow_source(options.flow, options.dis_preset))


def output_folder(options: RunOptions, sequence) -> Path | None:
    """`options.out` with `{sequence}` replaced by the sequence's folder name; None for no output."""
    if options.out is None:
        return None
    if isinstance(options.out, str) and "{sequence}" in options.out:
        return Path(options.out.replace("{sequence}", sequence_folder_name(sequence, options.input)))
    return Path(options.out)


def run_vo(options: RunOptions, model: nn.Module | Callable[[], nn.Module],
           echo: Callable[[str], None] | None = None) -> RunReport:
    """Run VO as `options` say (see the module docstring).

    Args:
        model: a `CUVO`, or a function returning one (called after the input and the output folder are
            checked, so a typo fails before the weights load).
        echo: receives the lines `cuvo run` prints (precision, files, ATE, exports, plot); None: silent.
    """
    from cuvo.models.flow.accelerate import describe_precision
    from cuvo.output_folder import prepare_output_dir
    from cuvo.vo.scale import needs_ground_truth, parse_scale

    say = echo or (lambda line: None)
    sequence = open_input(options)
    n_frames = frame_count(sequence, options)
    out_dir = output_folder(options, sequence)
    if out_dir is not None:
        prepare_output_dir(out_dir, run_owned(), options.overwrite, options.command)  # before the model loads
    if options.viewer is not None and options.viewer.record is not None:
        from cuvo.viz.viewer import check_record_path

        check_record_path(options.viewer.record)
    gt = ground_truth_of(sequence, options)
    scale = parse_scale(options.scale, frame_aligned_ground_truth(sequence, gt, n_frames)
                        if needs_ground_truth(options.scale) else None)
    if not isinstance(model, nn.Module):
        model = model()
    runner = runner_for(model, options, sequence.intrinsics, scale)
    say(describe_precision(options.precision, runner.precision.name, runner.device))
    result = _run(runner, sequence, options, gt, out_dir, n_frames, say)
    report = RunReport(sequence, result, gt, run_record(options, sequence, runner, result), out_dir)
    if out_dir is not None:
        say(f"{result.frames} poses -> {report.trajectory_path} ({options.format}), uncertainty -> "
            f"{report.uncertainty_path}, {result.seconds:.1f} s "
            f"({result.frames / max(result.seconds, 1e-9):.2f} frames/s)")
    _after_run(report, options, say)
    return report


def _run(runner, sequence, options: RunOptions, gt, out_dir: Path | None, n_frames: int, say):
    """The runner over the sequence, writing the files as it goes when there is an `out_dir`."""
    from contextlib import nullcontext

    from cuvo.vo.writer import RunWriter

    feed = _viewer_feed(options, sequence, gt) if options.viewer is not None else None
    progress = _progress(n_frames, not options.progress, options.command)
    writer = (RunWriter(out_dir, fmt=options.format, metadata=run_record(options, sequence, runner),
                        fsync=options.fsync) if out_dir is not None else None)
    with writer if writer is not None else nullcontext():
        if writer is not None:
            writer.incomplete = sequence.meta.get("incomplete")
        try:
            if feed is None:
                result = runner.run(sequence.frames(), writer=writer, progress=progress.update,
                                    max_frames=options.max_frames)
            else:
                result = runner.run(feed.frames(sequence.frames()), writer=feed.writer(writer),
                                    progress=progress.update, max_frames=options.max_frames,
                                    on_output=feed.on_output)
        except BaseException:
            if feed is not None:
                feed.close()  # the recording of what was shown; no waiting after a failed run
            raise
        finally:
            progress.close()
        if writer is not None:
            writer.metadata = run_record(options, sequence, runner, result)
    if feed is not None:
        recording = feed.close(wait=options.viewer.wait)
        if recording is not None:
            say(f"viewer recording -> {recording}")
    return result


def _after_run(report: RunReport, options: RunOptions, say) -> None:
    """ATE, exports and plot, as `options` ask."""
    trajectory, gt = report.trajectory, report.ground_truth
    if options.evaluate and gt is not None:
        report.ate, why = after_run.sim3_ate(trajectory, gt)
        if report.ate is None:
            print(f"no ATE: {why}", file=sys.stderr)
        else:
            say(f"ATE (sim3, {len(trajectory)} poses) against the ground truth: {report.ate:.4f} m")
    if report.out_dir is None:
        return
    report.exports = {}
    for fmt in options.export:
        report.exports[fmt] = after_run.export_run(report.sequence, trajectory, report.out_dir, fmt)
        say(f"{fmt} -> {report.exports[fmt]}")
    if options.plot:
        report.plot = after_run.plot_run(report.out_dir / PLOT_NAME, trajectory, gt, report.sequence.name,
                                         report.record["scale"])
        say(f"plot -> {report.plot}")


def _viewer_feed(options: RunOptions, sequence, gt):
    """The live viewer (imported only then: viser is an optional extra)."""
    from cuvo.viz.feed import RunFeed
    from cuvo.viz.viewer import LiveViewer

    viewer = LiveViewer(port=options.viewer.port, record=options.viewer.record,
                        title=f"{options.command}: {sequence.name}")
    viewer.set_camera(sequence.intrinsics, sequence.image_size)  # the frusta show whole frames
    print(f"viewer: {viewer.url}", file=sys.stderr, flush=True)
    return RunFeed(viewer, gt, sequence.poses)


class _NoProgress:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, disabled: bool, label: str):
    if disabled:
        return _NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc=label, file=sys.stderr, dynamic_ncols=True)
