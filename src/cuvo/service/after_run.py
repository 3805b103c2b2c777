"""What follows a run: the ATE against the ground truth, the COLMAP / nerfstudio export, the plot."""

from __future__ import annotations

import sys
from pathlib import Path

from cuvo.errors import UserError


def sim3_ate(trajectory, ground_truth) -> tuple[float | None, str | None]:
    """(ATE rmse in metres under sim3 alignment, None) or (None, why there is none)."""
    from cuvo.report.figures import align_to_ground_truth

    try:
        return align_to_ground_truth(trajectory, ground_truth, "sim3")[2], None
    except UserError as exc:
        return None, str(exc)


def export_run(sequence, trajectory, out_dir: Path, fmt: str) -> Path:
    """The run's poses for COLMAP / nerfstudio in `out_dir/FMT`, with the frames as PNGs in `out_dir/FMT/images`
    when they are not image files already."""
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


def plot_run(path: Path, trajectory, ground_truth, name: str, scale: str) -> Path:
    """The top view of the run (aligned sim3 over the ground truth when there is one that fits) -> `path`."""
    from cuvo.report.figures import plot_trajectories

    try:
        plot_trajectories(path, {"CUVO": trajectory}, ground_truth, protocol="sim3",
                          title=f"{name}: {len(trajectory)} poses, scale {scale}"
                                + (" (aligned sim3 to ground truth)" if ground_truth is not None else ""))
    except UserError as exc:
        if ground_truth is None:
            raise
        print(f"plot without ground truth ({exc})", file=sys.stderr)
        plot_trajectories(path, {"CUVO": trajectory}, None)
    return path
