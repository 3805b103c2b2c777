"""The notebook API: a model, frames in, a result out.

    import cuvo
    vo = cuvo.VO("cuvo_synthetic")                           # bundled name, checkpoint path or HF-layout folder
    result = vo.run("frames/", intrinsics=(fx, fy, cx, cy))  # folder | [paths] | video | bag | (N,H,W,3) array
    result.trajectory, result.uncertainty                    # Trajectory (N poses), (N-1,7) per pair
    result.save("out/"); result.plot()

    for image in camera:                                     # streaming, one frame at a time
        T_w_c = vo.step(image, intrinsics=(fx, fy, cx, cy))  # (4,4) camera-to-world, identity at frame 0

`VO` holds the model and the runner options; `VOResult` holds what one run gives: poses (OpenCV camera axes,
camera-to-world, monocular scale per `scale`), per-pair uncertainty, the input's intrinsics and image size.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cuvo.errors import UserError


@dataclass
class VOResult:
    """The outcome of `VO.run` (or of a stream of `VO.step` calls, `VO.result()`)."""

    trajectory: object
    """`cuvo.trajectory.Trajectory`: N timestamps and (N,4,4) `T_w_c`."""
    pose_uncertainty: np.ndarray
    """(N-1,6) the pose network's selected `[t, r]` uncertainty per pair (NaN for variants without +U)."""
    flow_uncertainty: np.ndarray
    """(N-1,) mean SEA-RAFT uncertainty U per pair."""
    intrinsics: np.ndarray
    """(4,) `fx, fy, cx, cy` of the input frames (after undistortion)."""
    image_size: tuple[int, int] | None
    """(H, W) of the input frames."""
    image_paths: list[Path] | None = None
    """The frames' files when the input was files (used by the COLMAP / nerfstudio export)."""
    ground_truth: object = None
    """The input's ground truth (`Trajectory`) when it had one."""
    metadata: dict = field(default_factory=dict)
    """What produced the result (weights, sizes, scale, timings), as written to `run.json`."""

    @property
    def timestamps(self) -> np.ndarray:
        """(N,) seconds."""
        return np.asarray(self.trajectory.timestamps)

    @property
    def poses(self) -> np.ndarray:
        """(N,4,4) float64 `T_w_c`."""
        return np.asarray(self.trajectory.T_w_c)

    @property
    def uncertainty(self) -> np.ndarray:
        """(N-1,7) `u_tx u_ty u_tz u_rx u_ry u_rz flow_u` per pair, keyed by the pair's second frame (the
        columns of `uncertainty.txt`)."""
        return np.concatenate([self.pose_uncertainty.reshape(-1, 6), self.flow_uncertainty.reshape(-1, 1)], axis=1)

    def __len__(self) -> int:
        return len(self.trajectory)

    def __repr__(self) -> str:
        return (f"VOResult({len(self)} poses, {self.timestamps[-1] - self.timestamps[0]:.3g} s, "
                f"path length {self.trajectory.length_m:.3g})")

    def save(self, folder, fmt: str = "tum", plot: bool = True, overwrite: bool = False) -> Path:
        """Write `trajectory.txt` (TUM or KITTI), `uncertainty.txt`, `run.json` and `trajectory.png` (the files
        of `cuvo run`) into `folder`. An existing `trajectory.txt` there is kept unless `overwrite`."""
        from cuvo.vo.writer import RunWriter

        out = Path(folder)
        if (out / "trajectory.txt").exists() and not overwrite:
            raise UserError(f"{out / 'trajectory.txt'} exists; pass overwrite=True or another folder")
        metadata = dict(self.metadata, intrinsics=[float(v) for v in self.intrinsics],
                        image_size=list(self.image_size) if self.image_size else None)
        with RunWriter(out, fmt=fmt, metadata=metadata) as writer:
            for k, (timestamp, T_w_c) in enumerate(zip(self.timestamps, np.array(self.poses))):
                if k == 0:
                    writer.write_frame(timestamp, T_w_c, first=True)
                else:
                    u = self.pose_uncertainty[k - 1]
                    writer.write_frame(timestamp, T_w_c, None if np.isnan(u).all() else u, self.flow_uncertainty[k - 1])
        if plot:
            from cuvo.report.figures import plot_trajectories

            plot_trajectories(out / "trajectory.png", {"CUVO": self.trajectory}, self._plot_gt())
        return out

    def _plot_gt(self):
        if self.ground_truth is None or len(self.ground_truth) < 3:
            return None
        return self.ground_truth

    def plot(self, ax=None, ground_truth=None, protocol: str = "sim3"):
        """Top view of the trajectory (over the ground truth, aligned under `protocol`, when there is one) into
        `ax` (default: a new figure). Returns the matplotlib figure."""
        from cuvo.report.figures import draw_trajectories, pyplot

        if ax is None:
            _, ax = pyplot().subplots(figsize=(6, 5))
        gt = ground_truth if ground_truth is not None else self._plot_gt()
        draw_trajectories(ax, {"CUVO": self.trajectory}, gt, protocol)
        return ax.figure

    def export(self, folder, fmt: str, image_paths=None, overwrite: bool = False) -> Path:
        """The camera model and poses in a mapping tool's format (`colmap` or `nerfstudio`); see
        `cuvo.vo.export_formats`. `image_paths` default to the input's files (arrays have none: pass paths of
        the images you saved)."""
        from cuvo.vo.export_formats import export_poses

        paths = image_paths if image_paths is not None else self.image_paths
        if self.image_size is None:
            raise UserError("export needs the frames' image size")
        return export_poses(folder, fmt, self.poses, self.intrinsics, self.image_size, paths, overwrite=overwrite)


class VO:
    """Monocular visual odometry with a CUVO model.

    Args:
        weights: a bundled name (`cuvo_synthetic`), a CUVO checkpoint, a training run folder, a Hugging
            Face-layout folder (`model.safetensors` + `config.json`), or a `CUVO` model.
        device: "cpu", "cuda", "cuda:1", ...
        scale: the monocular step scale: "unit" (default), "raw", "fixed:S" (see `cuvo.vo.scale`).
        size: (H, W) network input (default: the size the weights were trained at).
        batch_size: pairs per batch in `run` (default 1 on the CPU, 8 on CUDA).
        flow_iters: SEA-RAFT iterations (default: the model's).
        flow_weights: official SEA-RAFT weights replacing the checkpoint's flow network.
        precision: the networks' matrix work, "fp32" (default: the same result on every CPU), "bf16" or
            "auto" (bf16 where the device has native bf16 matrix units); recorded in the metadata.
    """

    def __init__(self, weights="cuvo_synthetic", device: str = "cpu", scale: str | float = "unit",
                 size: tuple[int, int] | None = None, batch_size: int | None = None, flow_iters: int | None = None,
                 flow_weights=None, precision: str = "fp32"):
        from torch import nn

        from cuvo.models.flow.accelerate.precision import resolve_precision
        from cuvo.models.provenance import network_size

        if isinstance(weights, nn.Module):
            self.model = weights.eval()
        else:
            from cuvo.weights.pretrained import load_model

            self.model = load_model(weights, flow_weights=flow_weights)
        self.device = device
        self.precision = resolve_precision(precision, device)
        self.scale = scale
        self.size = tuple(size) if size is not None else network_size(self.model)
        self.batch_size = batch_size
        self.flow_iters = flow_iters
        self._stream = None
        self._stream_poses: list[np.ndarray] = []
        self._stream_times: list[float] = []
        self._stream_pairs: list = []
        self._stream_intrinsics = None

    @classmethod
    def from_pretrained(cls, name_or_path, hub: bool = False, revision: str | None = None, **options) -> "VO":
        """A `VO` from a Hugging Face-layout folder (`model.safetensors`, `config.json`, `README.md`), a bundled
        name, or with `hub=True` a Hugging Face Hub repository id (needs `huggingface_hub`; downloaded to its
        cache). `options` go to `VO`."""
        from cuvo.weights.pretrained import resolve_pretrained

        return cls(resolve_pretrained(name_or_path, hub=hub, revision=revision), **options)

    @property
    def weights_record(self):
        """Where the model's weights came from (`cuvo.models.provenance.WeightsRecord`)."""
        from cuvo.models.provenance import weights_record

        return weights_record(self.model)

    def _options(self, frames, **options):
        """The run service's `RunOptions` for this `VO` and one input."""
        from cuvo.service.options import RunOptions

        return RunOptions(frames, scale=self.scale, size=self.size, batch_size=self.batch_size,
                          flow_iters=self.flow_iters, device=self.device, precision=self.precision, out=None,
                          plot=False, evaluate=False, **options)

    def run(self, frames, intrinsics=None, fps: float | None = None, topic: str | None = None, timestamps=None,
            ground_truth=None, scale=None, max_frames: int | None = None, progress: bool = False) -> VOResult:
        """Run VO over a whole input (see `cuvo.data.sources.open_source` for what `frames` may be).

        Args:
            intrinsics: `(fx, fy, cx, cy)`, text, a file or a `Camera`; optional where the input carries them.
            fps / timestamps: frame times for inputs without their own.
            topic: the image topic of a ROS bag.
            ground_truth: a trajectory file for a folder input (kept in the result, used by `plot`).
            scale: overrides the `VO`'s scale for this run ("gt" uses the ground truth's step lengths).
            max_frames: stop after this many frames.
            progress: show a progress bar on stderr.
        """
        from cuvo.data.sequence import ImageFiles
        from cuvo.service.run import run_vo

        options = self._options(frames, intrinsics=intrinsics, fps=fps, topic=topic, timestamps=timestamps,
                                ground_truth=None if ground_truth is None else str(ground_truth),
                                max_frames=max_frames, progress=progress, command="cuvo.VO.run",
                                **({} if scale is None else {"scale": scale}))
        report = run_vo(options, self.model)
        outcome, sequence = report.result, report.sequence
        paths = list(sequence.source.paths[:outcome.frames]) if isinstance(sequence.source, ImageFiles) else None
        return VOResult(outcome.trajectory, outcome.pose_uncertainty, outcome.flow_uncertainty,
                        np.asarray(sequence.intrinsics, dtype=np.float64), tuple(sequence.image_size), paths,
                        report.ground_truth, report.record)

    # -- streaming -------------------------------------------------------------------------------------

    def step(self, frame, timestamp: float | None = None, intrinsics=None) -> np.ndarray:
        """Feed one frame ((H,W,3) uint8 RGB, (H,W) gray, (3,H,W) tensor); returns its `T_w_c` (4,4) float64,
        the identity for the first frame. `intrinsics` (fx, fy, cx, cy) are needed with the first frame (and
        may change per frame). `result()` collects the stream so far; `reset()` starts a new one."""
        from cuvo.data.sources import camera_from

        if self._stream is None:
            camera = camera_from(intrinsics)
            if camera is None:
                raise UserError("the first vo.step(frame, intrinsics=(fx, fy, cx, cy)) needs the intrinsics")
            if camera.is_distorted:
                raise UserError("vo.step takes pinhole intrinsics fx, fy, cx, cy (undistort the frames first)")
            from cuvo.service.run import runner_for

            self._stream = runner_for(self.model, self._options(None), camera.intrinsics)
            self._stream_intrinsics = camera.intrinsics
        k = None if intrinsics is None else camera_from(intrinsics).intrinsics
        t = float(len(self._stream_times) if timestamp is None else timestamp)
        T_w_c = self._stream.step(frame, t, k)
        if not self._stream_poses:
            from cuvo.vo.frames import image_to_rgb_array

            self._stream_size = tuple(int(v) for v in image_to_rgb_array(frame).shape[:2])
        self._stream_times.append(t)
        self._stream_poses.append(T_w_c)
        if self._stream.last is not None:
            self._stream_pairs.append(self._stream.last)
        return T_w_c

    @property
    def last(self):
        """The last streamed pair's `PairEstimate` (motion, uncertainty), None before the second frame."""
        return None if self._stream is None else self._stream.last

    def result(self) -> VOResult:
        """The frames streamed through `step` since the last `reset`, as a `VOResult`."""
        from cuvo.trajectory.trajectory import Trajectory

        if not self._stream_poses:
            raise UserError("no frames streamed yet: call vo.step(frame, intrinsics=...) first")
        pairs = self._stream_pairs
        u_pose = np.stack([p.pose_uncertainty if p.pose_uncertainty is not None else np.full(6, np.nan)
                           for p in pairs]) if pairs else np.zeros((0, 6))
        u_flow = np.array([p.flow_uncertainty for p in pairs], dtype=np.float64)
        return VOResult(Trajectory(self._stream_times, np.stack(self._stream_poses)), u_pose, u_flow,
                        np.asarray(self._stream_intrinsics), self._stream_size, None, None,
                        {"command": "cuvo.VO.step", "weights": self.weights_record.to_json(), "network_size": list(self.size),
                         "scale": self._stream.scale.describe(), "precision": self._stream.precision.name})

    def reset(self) -> None:
        """Forget the stream: the next `step` is frame 0 of a new trajectory."""
        self._stream = None
        self._stream_poses, self._stream_times, self._stream_pairs = [], [], []

