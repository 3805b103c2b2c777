"""Measured dispatch: time the engine's candidate paths for SEA-RAFT on the machine it runs on and keep the fastest one
whose flow stays within the accuracy budget, in the manner of `torch.backends.cudnn.benchmark`.

    choice = tune(model, "bf16", (448, 640), 4, timer)   # measures once, then read from the cache
    engine = choice.engine(model)                                      # an AcceleratedSEARAFT (or the plain model)
    print(format_report(choice))                                       # what was chosen and why

Which path is fastest depends on the machine: on an AVX2-only EPYC the engine's fp32 kernels are 1.4x faster
than the plain modules; on an AVX-512-BF16 EPYC they gain nothing in fp32, and the plain modules under bf16
autocast beat the engine's bf16 with its float32 context encoder (docs/searaft.md, Precision and Speed). So
each path of `candidates(precision)` is timed in sequence mode (one new frame encoded, one pair estimated:
what the runner does per frame) on a probe pair, and its flow is compared with the plain fp32 modules':
a path is admissible when its mean end-point change is at most `BUDGET_MEAN_PX` and its 99th percentile at
most `BUDGET_P99_PX`. The verdict comes from real frames where they were measured (`REAL_PAIR_EPE`: 26 real
KITTI, TUM and Middlebury pairs through the bundled SEA-RAFT-S, `benchmarks/bf16_accuracy.py`), for the measured
size nearest the asked one; a path or weights without such a measurement are judged on the probe, its changes
scaled by `PROBE_FACTOR`. `bf16` admits the fp32 paths too (on a CPU without bf16 units they win).

The choice is cached per CPU model, torch version, device, threads, SEA-RAFT variant, size, iterations and
precision in `cache_path()` (`$CUVO_CACHE_DIR`, else `$XDG_CACHE_HOME/cuvo`, else `~/.cache/cuvo`).
"""

from __future__ import annotations

import json
import math
import os
import platform
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from cuvo.models.flow.accelerate.engine import FP32_STAGES, accelerate
from cuvo.models.flow.pairs import encode_frame, pair_flow

BUDGET_MEAN_PX = 0.05
"""Largest mean end-point change against plain fp32 for an admissible path (pixels at the model's input size)."""
BUDGET_P99_PX = 0.25
"""Largest 99th-percentile end-point change against plain fp32 for an admissible path."""
PROBE_FACTOR = 4.0
"""The probe pair's flow changes are multiplied by this before they meet the budget: a synthetic pair moves less
under reduced precision than real frames do (measured with the bundled weights on 26 real KITTI, TUM and
Middlebury pairs, `benchmarks/bf16_accuracy.py`: up to 3x at the 99th percentile at 448x640). With 4 the probe
reproduces the real pairs' verdicts at 448x640 and 112x160 (docs/searaft.md, Precision)."""
REAL_PAIR_EPE = {
    (448, 640): {"engine bf16, context fp32": (0.0051, 0.0260), "engine bf16, context bf16": (0.0406, 0.3355),
                 "engine bf16, context bf16 but its stem": (0.0208, 0.1502), "plain bf16 autocast": (0.0519, 0.4275)},
    (112, 160): {"engine bf16, context fp32": (0.0027, 0.0153), "engine bf16, context bf16": (0.0119, 0.0661),
                 "engine bf16, context bf16 but its stem": (0.0090, 0.0541), "plain bf16 autocast": (0.0167, 0.0914)},
}
"""{(H, W): {path: (mean, 99th percentile) end-point change [px] against plain fp32}} on real pairs, measured
with the bundled SEA-RAFT-S (docs/benchmarks/bf16_accuracy.json, which a test keeps equal to this table). A
synthetic pair does not rank the paths as real frames do (the probe moves least for the context encoder in
bf16 but its stem, real frames second least), so where these exist they decide."""
CACHE_FILE = "engine_tuning.json"


@dataclass(frozen=True)
class EnginePath:
    """One way to run SEA-RAFT inference."""

    name: str
    """Short label, e.g. "engine bf16, context bf16"."""
    precision: str
    """"fp32" or "bf16": the matrix work."""
    fused: bool
    """The engine's kernels (True) or the plain modules (False; under bf16 autocast when `precision` is bf16)."""
    fp32_stages: tuple[str, ...] = tuple(sorted(FP32_STAGES))
    """The engine's stages kept in float32 under bf16 (see `cuvo.models.flow.accelerate.STAGES`)."""

    def engine(self, model):
        """The network to call for this path (`accelerate(model, ...)`)."""
        if self.precision == "fp32" and not self.fused:
            return model
        return accelerate(model, self.precision, enabled=self.fused, fp32_stages=frozenset(self.fp32_stages))


def candidates(precision: str) -> list[EnginePath]:
    """The paths `tune` times for a requested precision ("fp32" or "bf16")."""
    fp32 = [EnginePath("engine fp32", "fp32", True), EnginePath("plain fp32", "fp32", False)]
    if precision == "fp32":
        return fp32
    if precision != "bf16":
        raise ValueError(f"tune: precision must be 'fp32' or 'bf16', got {precision!r}")
    context_bf16 = tuple(sorted(FP32_STAGES - {"context"}))
    stem_fp32 = tuple(sorted((FP32_STAGES - {"context"}) | {"context_stem"}))
    return [EnginePath("engine bf16, context fp32", "bf16", True),
            EnginePath("engine bf16, context bf16", "bf16", True, context_bf16),
            EnginePath("engine bf16, context bf16 but its stem", "bf16", True, stem_fp32),
            EnginePath("plain bf16 autocast", "bf16", False)] + fp32


@dataclass
class Measurement:
    """One path on the probe pair."""

    path: EnginePath
    seconds: float
    """Best sequence-mode time per frame."""
    epe_mean: float
    """Mean end-point change of its flow against plain fp32 (pixels)."""
    epe_p99: float
    admissible: bool
    basis: str = "probe"
    """What the verdict rests on: "real pairs at HxW" (`REAL_PAIR_EPE`), "probe x4", or "fp32"."""


@dataclass
class Choice:
    """What `tune` chose, and the measurements behind it."""

    path: EnginePath
    key: str
    measurements: list[Measurement] = field(default_factory=list)
    cached: bool = False
    """Read from the cache (no timing in this process)."""

    def engine(self, model):
        return self.path.engine(model)

    def to_json(self) -> dict:
        return {"path": asdict(self.path), "key": self.key,
                "measurements": [dict(asdict(m), path=asdict(m.path)) for m in self.measurements]}

    @staticmethod
    def from_json(data: dict) -> Choice:
        def path(d):
            return EnginePath(d["name"], d["precision"], bool(d["fused"]), tuple(d["fp32_stages"]))

        measurements = [Measurement(path(m["path"]), float(m["seconds"]), float(m["epe_mean"]), float(m["epe_p99"]),
                                    bool(m["admissible"]), str(m.get("basis", "probe")))
                        for m in data.get("measurements", [])]
        return Choice(path(data["path"]), str(data["key"]), measurements, cached=True)


def cache_path() -> Path:
    """The tuning cache file (see the module docstring)."""
    root = os.environ.get("CUVO_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "cuvo") if xdg else str(Path.home() / ".cache" / "cuvo")
    return Path(root) / CACHE_FILE


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else `platform.processor()`."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def tuning_key(model, precision: str, size: tuple[int, int], iters: int) -> str:
    """The cache key: machine, software and workload (the module docstring)."""
    device = next(model.parameters()).device
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else cpu_model()
    return "|".join([where, f"torch {torch.__version__}", device.type, f"{torch.get_num_threads()} threads",
                     f"SEA-RAFT {model.config.name}", f"{size[0]}x{size[1]}", f"{iters} iters", precision])


def _layer(H: int, W: int, generator: torch.Generator, cells=(4, 12, 36, 108)) -> torch.Tensor:
    """(1,3,H,W) multi-scale noise in [0,1], its finest scale near the pixel grid (real frames have edges)."""
    image = torch.zeros(1, 3, H, W)
    for k in cells:
        coarse = torch.rand(1, 3, k, max(2, k * W // H), generator=generator)
        image += torch.nn.functional.interpolate(coarse, size=(H, W), mode="bicubic", align_corners=False)
    return image / len(cells)


def _warp(image: torch.Tensor, theta) -> torch.Tensor:
    grid = torch.nn.functional.affine_grid(torch.tensor([theta]), tuple(image.shape), align_corners=False)
    return torch.nn.functional.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=False)


def probe_pair(size: tuple[int, int], device, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A (1,3,H,W) frame in [0,255] and the next one: a textured background seen after a zoom and pan, and
    textured rectangles that move another way (motion boundaries and occlusions, where reduced precision
    moves the flow most); from a fixed seed, no data files, so every path sees the same flow problem."""
    H, W = size
    generator = torch.Generator().manual_seed(seed)
    background = _layer(H, W, generator)
    foreground = _layer(H, W, generator)
    mask = torch.zeros(1, 1, H, W)
    for _ in range(6):
        h, w = (int(v) for v in (torch.rand(2, generator=generator) * torch.tensor([H / 3, W / 3]) + 8))
        top, left = int(torch.randint(0, max(1, H - h), (1,), generator=generator)), \
            int(torch.randint(0, max(1, W - w), (1,), generator=generator))
        mask[..., top:top + h, left:left + w] = 1.0

    def frame(theta_bg, theta_fg):
        fg_mask = _warp(mask, theta_fg).round()
        return _warp(background, theta_bg) * (1 - fg_mask) + _warp(foreground, theta_fg) * fg_mask

    first = frame([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    second = frame([[1.03, 0.0, 0.02], [0.0, 1.03, -0.01]], [[0.99, 0.02, -0.03], [-0.02, 0.99, 0.02]])
    return (first.clamp(0, 1) * 255).to(device), (second.clamp(0, 1) * 255).to(device)


def _sequence_step(net, first, second, iters: int) -> torch.Tensor:
    """One runner step: encode the new frame, estimate the pair with the previous frame's encoding."""
    frame0 = encode_frame(net, first, iters)
    frame1 = encode_frame(net, second, iters)

    def step():
        encoded = encode_frame(net, second, iters)
        return pair_flow(net, frame0, encoded, iters, intermediate=False).flow

    return step, pair_flow(net, frame0, frame1, iters, intermediate=False).flow


Timer = Callable[[EnginePath, Callable[[], object]], float]
"""`timer(path, step) -> seconds` of one sequence-mode step of `path` (the caller's clock and device sync, e.g.
the best of a few `cuvo.report.timing.time_calls`; fake in tests)."""


def real_pair_epe(path: EnginePath, size: tuple[int, int]) -> tuple[tuple[int, int], tuple[float, float]] | None:
    """(measured size, (mean, p99)) of `path` on real pairs at the measured size nearest `size` (by pixel
    count), or None where it was not measured."""
    measured = [s for s, paths in REAL_PAIR_EPE.items() if path.name in paths]
    if not measured:
        return None
    pixels = size[0] * size[1]
    nearest = min(measured, key=lambda s: abs(math.log(s[0] * s[1] / pixels)))
    return nearest, REAL_PAIR_EPE[nearest][path.name]


def _admissible(path: EnginePath, size, epe_mean: float, epe_p99: float, flow_variant: str) -> tuple[bool, str]:
    """Whether `path` keeps the flow within the budget, and on what that verdict rests."""
    real = real_pair_epe(path, size) if flow_variant == "S" else None
    if real is not None:
        (h, w), (mean, p99) = real
        return mean <= BUDGET_MEAN_PX and p99 <= BUDGET_P99_PX, f"real pairs at {h}x{w}"
    return (PROBE_FACTOR * epe_mean <= BUDGET_MEAN_PX and PROBE_FACTOR * epe_p99 <= BUDGET_P99_PX,
            f"probe x{PROBE_FACTOR:g}")


def measure(model, precision: str, size: tuple[int, int], iters: int, timer: Timer) -> list[Measurement]:
    """Every candidate path on the probe pair: its sequence-mode time by `timer`, its flow change against
    plain fp32, and whether it is admissible (`_admissible`)."""
    device = next(model.parameters()).device
    first, second = probe_pair(size, device)
    out = []
    with torch.inference_mode():
        _, reference = _sequence_step(model, first, second, iters)
        for path in candidates(precision):
            step, flow = _sequence_step(path.engine(model), first, second, iters)
            epe = (flow.float() - reference.float()).norm(dim=1).flatten()
            epe_mean, epe_p99 = float(epe.mean()), float(torch.quantile(epe, 0.99))
            seconds = timer(path, step)
            exact = path.precision == "fp32"  # equal to the reference up to float rounding
            ok, basis = (True, "fp32") if exact else _admissible(path, size, epe_mean, epe_p99, model.config.name)
            out.append(Measurement(path, float(seconds), epe_mean, epe_p99, ok, basis))
    return out


def choose(measurements: list[Measurement]) -> Measurement:
    """The fastest admissible measurement (plain fp32 is always admissible: it is the reference)."""
    admissible = [m for m in measurements if m.admissible]
    if not admissible:
        raise ValueError("tune: no admissible path")
    return min(admissible, key=lambda m: m.seconds)


def _read_cache(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def tune(model, precision: str, size: tuple[int, int], iters: int, timer: Timer, retune: bool = False,
         cache: Path | None = None) -> Choice:
    """The path for `model` (a `SEARAFT` in eval mode) at `size` (H, W) and `iters`, measured here or read from
    the cache (`retune`: measure again). A cache that cannot be written is skipped."""
    if precision not in ("fp32", "bf16"):
        raise ValueError(f"tune: precision must be 'fp32' or 'bf16', got {precision!r}")
    key = tuning_key(model, precision, size, iters)
    cache = cache_path() if cache is None else cache
    entries = _read_cache(cache)
    if not retune and key in entries:
        try:
            return Choice.from_json(entries[key])
        except (KeyError, TypeError, ValueError):
            pass  # an entry of an older layout: measure again
    measurements = measure(model, precision, size, iters, timer)
    choice = Choice(choose(measurements).path, key, measurements)
    entries[key] = choice.to_json()
    try:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_name(cache.name + f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(entries, indent=2) + "\n")
        os.replace(tmp, cache)
    except OSError:
        pass
    return choice


def format_report(choice: Choice) -> str:
    """The measurements as a table, the chosen path marked, and why."""
    lines = [f"engine tuning: {choice.key}" + (" (cached)" if choice.cached else ""),
             f"  {'path':38s} {'s/frame':>9s} {'probe EPE mean':>15s} {'p99':>7s}  within budget (by)"]
    for m in choice.measurements:
        mark = "<- chosen" if m.path == choice.path else ""
        lines.append(f"  {m.path.name:38s} {m.seconds:9.3f} {m.epe_mean:15.4f} {m.epe_p99:7.4f}  "
                     f"{'yes' if m.admissible else 'no ':3s} ({m.basis}) {mark}")
    lines.append(f"  chosen: {choice.path.name} (the fastest path whose flow moves at most {BUDGET_MEAN_PX} px on "
                 f"average and {BUDGET_P99_PX} px at the 99th percentile from plain fp32)")
    return "\n".join(lines)
