"""`RunOptions`: everything one VO run needs besides the model, as typed fields.

`cuvo run`, `cuvo demo`, `cuvo report figures` and `cuvo.VO` fill it from their own arguments; the run service
(`cuvo.service.run`) is the only code that reads it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cuvo.errors import UserError

EXPORT_FORMATS = ("colmap", "nerfstudio")
"""`export` formats; each writes the folder of its name in the run's output folder."""
PLOT_NAME = "trajectory.png"
"""The plot of a run, in its output folder."""

OPEN_ARGS = {"input": "input", "intrinsics": "intrinsics", "camera": "camera_file", "fps": "fps",
             "timestamps": "timestamps", "gt": "ground_truth", "gt_format": "ground_truth_format", "root": "root",
             "skip_bad": "skip_bad", "max_frames": "max_frames", "topic": "topic"}
"""run.json `open_args` key -> `RunOptions` field: how the input was opened (so a report can reopen it)."""


@dataclass(frozen=True)
class ViewerOptions:
    """The live viewer of a run (needs `cuvo[viz]`; see docs/viewer.md)."""

    port: int = 8080
    """Port of the page on 127.0.0.1 (the next free one if busy)."""
    record: str | None = None
    """Also record the 3D view: `.html` plays back in any browser, `.viser` is viser's file."""
    wait: bool = False
    """Keep serving the page after the run until Ctrl+C."""


@dataclass(frozen=True)
class RunOptions:
    """One run of VO over one input. Defaults are those of `cuvo run`."""

    input: object
    """The frames: an image folder, a video, a ROS bag, `DATASET:SEQUENCE`, a list of image paths, an
    (N,H,W[,3]) array / (N,3,H,W) tensor / list of images, or a `FrameSequence` (`cuvo.data.sources`)."""
    intrinsics: object = None
    """`fx, fy, cx, cy` of the frames (pixels): a `Camera`, 4 numbers, or text `fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]`;
    None where the input carries them."""
    camera_file: str | None = None
    """An intrinsics file (YAML/JSON/text, EuRoC sensor.yaml) instead of `intrinsics`."""
    fps: float | None = None
    """Frame rate of an input without timestamps (t = index / fps)."""
    timestamps: object = None
    """A timestamps file of an image folder (one per frame), or (N,) seconds for paths / arrays."""
    topic: str | None = None
    """Image topic of a ROS bag (default: its only image topic)."""
    root: str | None = None
    """Dataset root of a `DATASET:SEQUENCE` input (default: the config or `CUVO_DATA_ROOT`)."""
    skip_bad: bool = False
    """Leave out frames that do not decode (default: stop with an error)."""
    max_frames: int | None = None
    """Stop after this many frames."""
    ground_truth: str | None = None
    """A ground-truth trajectory file (for `scale="gt"`, the ATE and the plot); a dataset brings its own."""
    ground_truth_format: str | None = None
    """Format of `ground_truth` (default: guessed)."""
    name: str | None = None
    """The sequence name in run.json (default: the input's own)."""

    size: tuple[int, int] | None = None
    """(H, W) network input (default: `cuvo.models.cuvo.network_size(model)`, the size the weights were trained
    at; frames are cropped to the paper's field of view and resized to it)."""
    batch_size: int | None = None
    """Pairs per batch (default 1 on the CPU, 8 on CUDA)."""
    flow_iters: int | None = None
    """SEA-RAFT iterations (default: the model's)."""
    device: str = "cpu"
    """"cpu" or "cuda[:N]"."""
    precision: str = "fp32"
    """The networks' matrix work as asked: "fp32", "bf16" or "auto" (bf16 where the device has native bf16 units);
    the runner resolves it once into a `cuvo.models.flow.accelerate.precision.Precision` for the device."""
    flow: str = "model"
    """Each pair's flow: "model" (the model's SEA-RAFT, the paper's CUVO) or "dis" (OpenCV's DIS, beyond the
    paper; `cuvo.vo.flow_source`)."""
    dis_preset: str | None = None
    """DIS preset with `flow="dis"` (default: ultrafast)."""
    refine: bool = False
    """Beyond the paper: refine each pair's pose on the dense flow, weighted by the flow uncertainty."""
    scale: str | float = "unit"
    """Scale of each monocular step: "unit", "raw", "fixed:S" (or the number S) or "gt" (the ground-truth step;
    needs ground truth), `cuvo.vo.scale`."""

    out: str | Path | None = None
    """Output folder; None runs without writing files (the caller saves the result, `cuvo.VO`)."""
    overwrite: bool = False
    """Write into a non-empty `out`: replace the files of an earlier run, keep all others."""
    format: str = "tum"
    """Trajectory file format: "tum" or "kitti"."""
    fsync: bool = False
    """fsync the files after every frame (survives power loss)."""
    export: tuple[str, ...] = ()
    """Also write the camera and poses for these tools (`EXPORT_FORMATS`) into `out/<format>`."""
    plot: bool = True
    """Write `out/trajectory.png`."""
    evaluate: bool = True
    """Print the ATE (sim3) against the ground truth when there is one."""
    progress: bool = False
    """Show a progress bar on stderr."""
    viewer: ViewerOptions | None = None
    """Serve the live viewer during the run."""
    command: str = "cuvo run"
    """Who runs it, as run.json and error messages name it."""

    def __post_init__(self):
        unknown = [fmt for fmt in self.export if fmt not in EXPORT_FORMATS]
        if unknown:
            raise UserError(f"export format {unknown[0]!r}: choose from {', '.join(EXPORT_FORMATS)}")
        if self.intrinsics is not None and self.camera_file is not None:
            raise UserError("give the intrinsics or an intrinsics file, not both")

    def open_args(self) -> dict | None:
        """The run.json `open_args`: how to reopen the input (existing paths made absolute); None when the
        input is not a path or a spec (arrays, a `FrameSequence`)."""
        import os

        if not isinstance(self.input, (str, os.PathLike)):
            return None
        return {key: _absolute(getattr(self, name)) for key, name in OPEN_ARGS.items()}

    @classmethod
    def reopen(cls, open_args: dict, **options) -> "RunOptions":
        """The options that reopen the input a run.json's `open_args` describe (`options` add to them)."""
        values = {name: open_args.get(key) for key, name in OPEN_ARGS.items()}
        values["skip_bad"] = bool(values["skip_bad"])
        return cls(**values, **options)


def _absolute(value):
    """An option value that names an existing file or folder -> its absolute path (so run.json can be reused
    from another working directory); anything else unchanged."""
    if isinstance(value, (str, Path)) and str(value) and Path(value).exists():
        return str(Path(value).resolve())
    return value
