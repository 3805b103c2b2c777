"""The VO runner: frames in, trajectory out.

    from cuvo.vo import VORunner
    from cuvo.weights.checkpoint import load_cuvo

    runner = VORunner(load_cuvo("cuvo_synthetic"), intrinsics=(fx, fy, cx, cy), scale="unit")
    # live camera: one frame at a time
    for timestamp, image in camera:                 # (H,W,3) uint8 RGB, (H,W) gray, or (3,H,W) tensor
        T_w_c = runner.step(image, timestamp)       # (4,4) float64 camera-to-world, identity at frame 0
    # a whole sequence: feature reuse + batched pairs, written to disk as it goes
    result = runner.run(frames, writer=RunWriter("out/"))   # frames yields (timestamp, image)
    result.trajectory                               # cuvo.trajectory.Trajectory

Per frame the runner centre-crops the image to the paper's field of view (`cuvo.vo.frames.paper_view`),
resizes the crop to the network size (`cuvo.models.provenance.network_size(model)` by default: the size the
weights were trained at), moves the intrinsics the same way, runs SEA-RAFT and the pose network and integrates
`T_w_c(k+1) = T_w_c(k) @ scale(T_ck_ck+1)`.

With `flow="dis"` (beyond the paper, `cuvo.vo.flow_source`) each pair's flow is OpenCV's DIS on the same
prepared frames instead: SEA-RAFT is never called, the pose network runs as in stage 1 (no context C, a constant
U), and the per-pair uncertainties are NaN (DIS gives no U to select by or report).

The runner reaches the model only through its pair API (`CUVO.encode`, `CUVO.pair`). Sequence mode (`run`)
encodes each frame once (its SEA-RAFT feature-encoder output) and reuses it as the second image of one pair
and the first image of the next (docs/design.md §8); `batch_size` consecutive pairs go through the context encoder,
the refinement and the pose network as one batch. The context encoder sees both images of a pair and cannot
be shared. Streaming (`step`) reuses the previous frame's encoding the same way. Results are equal to calling
the model pair by pair (up to float rounding of batched convolutions).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from cuvo.errors import UserError
from cuvo.models.flow import FrameFeatures
from cuvo.models.flow.accelerate import DEFAULT_PRECISION, resolve_precision
from cuvo.models.flow.accelerate.precision import Precision
from cuvo.models.provenance import network_size
from cuvo.trajectory.trajectory import Trajectory
from cuvo.vo.flow_source import FlowSource, flow_source
from cuvo.vo.frames import paper_view, prepare_frame, unpack_frame
from cuvo.vo.refine import RefineConfig, refine_motions
from cuvo.vo.scale import ScalePolicy, parse_scale


# -- results -------------------------------------------------------------------------------------------


@dataclass
class PairEstimate:
    """The estimate for pair (k, k+1), k = `index`."""

    index: int
    timestamp: float
    """Timestamp of the pair's second frame."""
    T_c0_c1: np.ndarray
    """(4,4) the network's motion (OpenCV axes), translation as predicted (refined on the flow with `refine`)."""
    T_c0_c1_scaled: np.ndarray
    """(4,4) after the scale policy: what was integrated."""
    pose_uncertainty: np.ndarray | None
    """(6,) patch-weighted selected uncertainty of `[t, r]` (network-encoding axes); None without +U and with
    DIS flow (whose constant U would make it a constant, not a measurement)."""
    flow_uncertainty: float
    """Mean of SEA-RAFT's U over the image; NaN with DIS flow (DIS gives no uncertainty)."""


@dataclass
class SequenceResult:
    """What `VORunner.run` returns."""

    trajectory: Trajectory
    """N poses."""
    pairs: list[PairEstimate]
    """N-1 pair estimates."""
    seconds: float
    """Wall time of the whole run (frame decoding and writing included)."""
    model_seconds: float = 0.0
    """Time spent in the networks (and pre/post-processing on the device)."""
    frames: int = 0
    scale: str = ""
    extras: dict = field(default_factory=dict)

    @property
    def motions(self) -> np.ndarray:
        """(N-1,4,4) raw network motions."""
        return np.stack([p.T_c0_c1 for p in self.pairs]) if self.pairs else np.zeros((0, 4, 4))

    @property
    def pose_uncertainty(self) -> np.ndarray:
        """(N-1,6), NaN where not given."""
        rows = [p.pose_uncertainty if p.pose_uncertainty is not None else np.full(6, np.nan) for p in self.pairs]
        return np.stack(rows) if rows else np.zeros((0, 6))

    @property
    def flow_uncertainty(self) -> np.ndarray:
        """(N-1,)."""
        return np.array([p.flow_uncertainty for p in self.pairs], dtype=np.float64)


# -- uncertainty -------------------------------------------------------------------------------------


def pose_uncertainty(output, patch_size: int) -> torch.Tensor | None:
    """(B,6) per-pair pose uncertainty: Σ_n W_n · min_{patch n} U^δ for each of the 6 channels (the expected
    uncertainty of the selected pixels under the selection weights); None for variants without +U."""
    if output.uncertainty_T is None or output.patch_weights is None:
        return None
    u = torch.cat([output.uncertainty_T, output.uncertainty_R], dim=1).float()
    u_min = -F.max_pool2d(-u, patch_size)
    return (output.patch_weights.float() * u_min).flatten(2).sum(-1)


# -- the runner ------------------------------------------------------------------------------------------


class VORunner:
    """Monocular VO with a CUVO model: streaming (`step`) and sequence mode (`run`).

    Args:
        model: a `cuvo.models.cuvo.CUVO` (see `cuvo.weights.checkpoint.load_cuvo`); put in eval mode here.
        intrinsics: `fx, fy, cx, cy` of the input frames (pixels of the original images); frames may also carry
            their own (`(timestamp, image, intrinsics)`).
        scale: a `ScalePolicy` or spec (`unit`, `raw`, `fixed:S`, `gt` with `ground_truth`).
        ground_truth: (N,4,4) poses (or a `Trajectory`) for `scale="gt"`.
        device: "cpu", "cuda", "cuda:1", ... (or a torch.device).
        size: (H, W) of the network input; default `cuvo.models.provenance.network_size(model)`, the size the
            weights were trained at (448x640 in the paper; a model runs at other sizes with the same 1/d
            pose-input rule, but flow values then differ from its training).
        batch_size: pairs per batch in sequence mode (default 1 on the CPU, 8 on CUDA; see docs/runner.md).
        view: (H, W) crop window of each frame before it is resized to `size` (default `paper_view(size)`: the
            field of view of the paper's 448x640 crop; equal to `size` for sizes of height 448 and more).
        flow_iters: SEA-RAFT iterations (default: the model's config).
        precision: the networks' matrix work: a `Precision` (`Precision("bf16", emulate=True)`: bf16 numbers on
            float32 tensors, for hardware without bf16 kernels), or a name resolved for the device: "fp32"
            (default, `DEFAULT_PRECISION`), "bf16" or "auto" (bf16 where the hardware has native bf16 matrix
            units, `cuvo.models.flow.accelerate.resolve_precision`). The `Precision` used is `self.precision`.
            Geometry stays float64.
        channels_last: NHWC memory format for the convolutions.
        refine: beyond the paper: refine each pair's motion on its dense flow, weighted by the flow
            uncertainty (`cuvo.vo.refine`); True for the default `RefineConfig`, or a `RefineConfig`.
            Off by default: the paper's pure CUVO. With DIS flow every correspondence weighs the same.
        flow: a `cuvo.vo.flow_source.FlowSource`, or its name: "model" (default: the model's SEA-RAFT, the
            paper's CUVO) or "dis": beyond the paper, OpenCV's DIS flow on the prepared frames (`cuvo.vo.dis`),
            for models without usable flow weights; the pose network then runs without C and with a constant U,
            `flow_iters` and SEA-RAFT's weights are unused, and the uncertainties are NaN.
        dis_preset: DIS preset with `flow="dis"` (`cuvo.vo.dis.PRESETS`; default ultrafast).
    """

    def __init__(self, model, intrinsics=None, scale: ScalePolicy | str | float | None = "unit", ground_truth=None,
                 device: str | torch.device = "cpu", size: tuple[int, int] | None = None, batch_size: int | None = None,
                 flow_iters: int | None = None, view: tuple[int, int] | None = None, precision: Precision | str = DEFAULT_PRECISION,
                 channels_last: bool = False, refine: RefineConfig | bool | None = None,
                 flow: FlowSource | str = "model", dis_preset: str | None = None):
        self.flow_source = flow_source(flow, dis_preset) if isinstance(flow, str) else flow
        self.device = resolve_device(device)
        self.refine = RefineConfig() if refine is True else (refine or None)
        self.model = model.to(self.device).eval()
        if channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.channels_last = channels_last
        self.intrinsics = None if intrinsics is None else tuple(float(v) for v in np.asarray(intrinsics).reshape(4))
        self.scale = parse_scale(scale, ground_truth)
        size = network_size(model) if size is None else size
        self.size = (int(size[0]), int(size[1]))
        self.view = paper_view(self.size) if view is None else (int(view[0]), int(view[1]))
        if self.view[0] < self.size[0] or self.view[1] < self.size[1]:
            raise UserError(f"crop window {self.view[0]}x{self.view[1]} is smaller than the network size "
                            f"{self.size[0]}x{self.size[1]}")
        if batch_size is None:  # batching pairs pays on a GPU; a CPU is already busy with one pair
            batch_size = 8 if self.device.type == "cuda" else 1
        if batch_size < 1:
            raise UserError(f"batch size must be at least 1, got {batch_size}")
        self.batch_size = int(batch_size)
        self.flow_iters = model.config.flow_iters if flow_iters is None else int(flow_iters)
        self.precision = (precision if isinstance(precision, Precision)
                          else Precision(resolve_precision(precision, self.device)))
        self.patch_size = model.pose_net.config.patch_size
        self._check_size()
        self.reset()

    # -- state -----------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Start a new trajectory (the next frame is frame 0, at the identity)."""
        self._previous = None  # (FrameFeatures of 1 frame, intrinsics (4,))
        self._pose = np.eye(4)
        self._index = 0
        self.model_seconds = 0.0
        self.last: PairEstimate | None = None
        self.last_output = None

    @property
    def frames_seen(self) -> int:
        return self._index

    def _check_size(self) -> None:
        check_network_size(self.model, self.size)

    # -- frames ----------------------------------------------------------------------------------------

    def _prepare(self, image, intrinsics) -> tuple[torch.Tensor, torch.Tensor]:
        intrinsics = intrinsics if intrinsics is not None else self.intrinsics
        if intrinsics is None:
            raise UserError("no camera intrinsics: pass intrinsics=(fx, fy, cx, cy) or give them with each frame")
        tensor, k = prepare_frame(image, intrinsics, self.size, self.view)
        return tensor, k

    def _encode(self, images: torch.Tensor) -> FrameFeatures | torch.Tensor:
        """(B,3,H,W) prepared frames (host) -> what the flow source pairs (`FlowSource.encode`)."""
        return self.flow_source.encode(self, images)

    def _cat(self, frames: list) -> FrameFeatures | torch.Tensor:
        return self.flow_source.cat(frames)

    def _pairs(self, first: FrameFeatures | torch.Tensor, second: FrameFeatures | torch.Tensor,
               intrinsics: torch.Tensor):
        """Batched pairs (B,...) -> CUVOOutput."""
        return self.flow_source.pairs(self, first, second, intrinsics)

    def _integrate(self, output, timestamps: list[float],
                   intrinsics: torch.Tensor) -> list[tuple[PairEstimate, np.ndarray]]:
        """Scale and chain the batch's motions -> [(estimate, T_w_c of the pair's second frame)].
        `intrinsics`: (B,4) of the pairs' first frames, in network pixels."""
        motions = output.T_c0_c1.detach().cpu()  # float64, whatever precision the networks ran in
        measured = self.flow_source.has_uncertainty
        if self.refine is not None:  # without a measured U (DIS): uniform weights
            motions = refine_motions(motions, output.flow.detach().float().cpu(), intrinsics.double().cpu(),
                                     output.uncertainty.detach().float().cpu() if measured else None, self.refine)
        motions = motions.numpy()
        u_pose = pose_uncertainty(output, self.patch_size) if measured else None
        u_pose = None if u_pose is None else u_pose.detach().double().cpu().numpy()
        u_flow = (output.uncertainty.detach().float().mean(dim=(1, 2, 3)).double().cpu().numpy() if measured
                  else np.full(len(timestamps), np.nan))
        estimates = []
        for b, timestamp in enumerate(timestamps):
            pair_index = self._index - 1
            scaled = self.scale.apply(pair_index, motions[b])
            self._pose = self._pose @ scaled
            estimates.append((PairEstimate(pair_index, float(timestamp), motions[b], scaled,
                                           None if u_pose is None else u_pose[b], float(u_flow[b])),
                              self._pose.copy()))
            self._index += 1
        return estimates

    # -- streaming -------------------------------------------------------------------------------------

    @torch.inference_mode()
    def step(self, image, timestamp: float | None = None, intrinsics=None) -> np.ndarray:
        """Feed one frame; returns its pose `T_w_c` (4,4) float64 (the identity for the first frame).

        The pair's details are in `self.last` (a `PairEstimate`, None after the first frame) and the model's
        full output in `self.last_output`.
        """
        timestamp = float(self._index if timestamp is None else timestamp)
        tensor, k = self._prepare(image, intrinsics)
        frame = self._encode(tensor[None])
        if self._previous is None:
            self._previous = (frame, k)
            self._index = 1
            self._pose = np.eye(4)
            self.last, self.last_output = None, None
            return self._pose.copy()
        prev_frame, prev_k = self._previous
        output = self._pairs(prev_frame, frame, prev_k[None])
        self._previous = (frame, k)
        self.last = self._integrate(output, [timestamp], prev_k[None])[0][0]
        self.last_output = output
        return self._pose.copy()

    # -- sequence mode ---------------------------------------------------------------------------------

    def iter_run(self, frames: Iterable, max_frames: int | None = None,
                 on_output: Callable | None = None) -> Iterator[tuple[float, np.ndarray, PairEstimate | None]]:
        """Sequence mode as a generator: yields `(timestamp, T_w_c, pair estimate or None)` per frame, in
        order, as soon as each batch is done (so a caller can write and flush each pose).

        `on_output(first_pair_index, CUVOOutput)` is called for every batch (e.g. to keep maps for figures).
        """
        self.reset()
        iterator = iter(frames)
        pending: list[tuple[float, torch.Tensor, torch.Tensor]] = []
        index = 0
        exhausted = False
        while not exhausted:
            while len(pending) < self.batch_size:
                if max_frames is not None and index >= max_frames:
                    exhausted = True
                    break
                try:
                    item = next(iterator)
                except StopIteration:
                    exhausted = True
                    break
                timestamp, image, k = unpack_frame(item, index)
                tensor, k = self._prepare(image, k)
                index += 1
                if self._previous is None and not pending:
                    start = time.perf_counter()
                    with torch.inference_mode():
                        self._previous = (self._encode(tensor[None]), k)
                    self.model_seconds += time.perf_counter() - start
                    self._index = 1
                    yield timestamp, self._pose.copy(), None
                    continue
                pending.append((timestamp, tensor, k))
            if not pending:
                break
            yield from self._run_batch(pending, on_output)
            pending = []

    def _run_batch(self, pending, on_output):
        start = time.perf_counter()
        timestamps = [p[0] for p in pending]
        images = torch.stack([p[1] for p in pending])
        prev_frame, prev_k = self._previous
        with torch.inference_mode():
            frames = self._encode(images)
            first = self._cat([prev_frame, frames[:-1]])
            intrinsics = torch.stack([prev_k] + [p[2] for p in pending[:-1]])
            output = self._pairs(first, frames, intrinsics)
        self._previous = (frames[-1:], pending[-1][2])
        if on_output is not None:
            on_output(self._index - 1, output)
        results = self._integrate(output, timestamps, intrinsics)
        self.model_seconds += time.perf_counter() - start
        self.last, self.last_output = results[-1][0], output
        for estimate, T_w_c in results:
            yield estimate.timestamp, T_w_c, estimate

    def run(self, frames: Iterable, writer=None, progress: Callable | None = None, max_frames: int | None = None,
            on_output: Callable | None = None) -> SequenceResult:
        """Sequence mode over `frames` (items as in `unpack_frame`) -> `SequenceResult`.

        Args:
            writer: a `cuvo.vo.writer.RunWriter` (or anything with `write_frame`): every pose is written and
                flushed as soon as it is computed.
            progress: called with the number of frames done after each frame (e.g. a tqdm's `update`).
            max_frames: stop after this many frames.
            on_output: see `iter_run`.
        """
        timestamps, poses, pairs = [], [], []
        start = time.perf_counter()
        for timestamp, T_w_c, estimate in self.iter_run(frames, max_frames=max_frames, on_output=on_output):
            if writer is not None:
                if estimate is None:
                    writer.write_frame(timestamp, T_w_c, first=True)
                else:
                    writer.write_frame(timestamp, T_w_c, estimate.pose_uncertainty, estimate.flow_uncertainty)
            timestamps.append(timestamp)
            poses.append(T_w_c)
            if estimate is not None:
                pairs.append(estimate)
            if progress is not None:
                progress(1)
        if not poses:
            raise UserError("the input has no frames")
        seconds = time.perf_counter() - start
        return SequenceResult(Trajectory(np.asarray(timestamps, dtype=np.float64), np.stack(poses)), pairs, seconds,
                              self.model_seconds, frames=len(poses), scale=self.scale.describe())


def check_network_size(model, size: tuple[int, int]) -> None:
    """Raise `UserError` unless the model takes a (H, W) flow-network input (see `CUVO.check_image_size`)."""
    try:
        model.check_image_size(int(size[0]), int(size[1]))
    except UserError as error:
        raise UserError(f"network size {size[0]}x{size[1]}: {str(error).removeprefix('CUVO: ')}") from None


def resolve_device(device: str | torch.device) -> torch.device:
    """A torch.device, with a clear `UserError` when CUDA is asked for but not available."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise UserError(f"unknown device {device!r} (use cpu or cuda)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device is available on this machine (use --device cpu)")
    return dev
