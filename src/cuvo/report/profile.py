"""Resource profile of a CUVO model in the layout of the paper's Table V: parameters, peak memory, FLOPs,
latency and FPS of the flow network, the pose network and the whole model, at the paper's sizes.

    from cuvo.report.profile import profile_model, format_table
    report = profile_model(load_cuvo("random"), device="cpu")
    print(format_table(report))           # markdown; report.to_dict() for JSON

What is measured (batch 1 unless asked otherwise, one image pair of `size`, default 448x640):

The model is run through its pair API (`CUVO.encode`, `CUVO.flow`, `CUVO.pose_from_flow`, `forward`):
- Flow: SEA-RAFT on a full pair (`encode` both frames, then `flow`: both feature encodings, context encoder,
  refinement). "Flow (sequence)" is the per-frame cost in sequence mode: `encode` the new frame, then `flow`
  with the previous frame's encoding reused.
- Pose: everything after SEA-RAFT (`pose_from_flow`): U from the MoL head, the 1/4 inputs and the pose
  network (context attention, decoder, uncertainty selection, heads), on real SEA-RAFT outputs.
- Total: `CUVO.forward` on the pair.
- Params: parameter count. FLOPs: `torch.utils.flop_counter` (convolutions and matrix products, 2 FLOPs per
  multiply-add; see `cuvo.models.summary`); the paper's "FLOPs" are multiply-adds (GMAC column).
- Latency: median wall time of `repeats` runs after `warmup` runs (CUDA synchronised); FPS = 1 / latency.
- Peak memory: the component's parameter bytes + the largest extra memory allocated during its forward
  (CUDA: `torch.cuda.max_memory_allocated`; CPU: the PyTorch profiler's allocation trace).
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import statistics
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import torch

from cuvo.errors import UserError
from cuvo.report.timing import synchronize, time_calls

PAPER_TABLE_V = {
    "Flow": {"params_m": 8.80, "memory_gb": 0.46, "gflops": 144.42},
    "Pose": {"params_m": 19.92, "memory_gb": 0.26, "gflops": 1.59},
    "Total": {"params_m": 28.72, "memory_gb": 0.72, "gflops": 146.01, "fps": 62.74},
}
"""The paper's Table V row for CUVO (RTX 4090; its FLOPs are multiply-adds)."""


@dataclass
class ComponentProfile:
    """One row of the table."""

    name: str
    params: int
    flops: int | None
    latency_ms: float | None
    latency_all_ms: list[float] = field(default_factory=list)
    peak_memory_bytes: int | None = None

    @property
    def fps(self) -> float | None:
        return None if not self.latency_ms else 1000.0 / self.latency_ms

    @property
    def achieved_gflops(self) -> float | None:
        if not self.latency_ms or not self.flops:
            return None
        return self.flops / (self.latency_ms / 1000.0) / 1e9


@dataclass
class ProfileReport:
    """A whole profile: the rows and how they were measured."""

    device: str
    device_name: str
    variant: str
    flow_variant: str
    size: tuple[int, int]
    batch: int
    flow_iters: int
    precision: str
    """"fp32" or "bf16": the networks' matrix work (`cuvo.models.flow.accelerate`)."""
    threads: int
    warmup: int
    repeats: int
    rows: list[ComponentProfile]
    peak_gflops: float | None = None
    torch_version: str = torch.__version__

    def row(self, name: str) -> ComponentProfile:
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(name)

    def to_dict(self) -> dict:
        rows = []
        for r in self.rows:
            item = asdict(r)
            item.update(
                params_m=r.params / 1e6,
                gflops=None if r.flops is None else r.flops / 1e9,
                gmacs=None if r.flops is None else r.flops / 2e9,
                fps=r.fps,
                achieved_gflops_per_s=r.achieved_gflops,
                fraction_of_peak=(r.achieved_gflops / self.peak_gflops
                                  if r.achieved_gflops and self.peak_gflops else None),
                peak_memory_gb=None if r.peak_memory_bytes is None else r.peak_memory_bytes / 1e9,
            )
            rows.append(item)
        data = {k: v for k, v in asdict(self).items() if k != "rows"}
        data["size"] = list(self.size)
        data["rows"] = rows
        data["paper_table_v"] = PAPER_TABLE_V
        data["notes"] = {
            "flops": "torch.utils.flop_counter: conv + matmul, 2 FLOPs per multiply-add; the paper's FLOPs are MACs",
            "memory": "parameters + peak extra allocation during the forward (CUDA max_memory_allocated; CPU "
                      "profiler allocation trace)",
            "latency": "median over repeats, batch as given; FPS = batch / latency",
        }
        return data

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


# -- measuring ---------------------------------------------------------------------------------------


def peak_extra_memory(fn, device: torch.device) -> int:
    """The largest amount of memory allocated during `fn()` beyond what was allocated before (bytes)."""
    if device.type == "cuda":
        synchronize(device)
        before = torch.cuda.memory_allocated(device)
        torch.cuda.reset_peak_memory_stats(device)
        fn()
        synchronize(device)
        return int(torch.cuda.max_memory_allocated(device) - before)
    from torch.profiler import ProfilerActivity, profile

    with tempfile.TemporaryDirectory() as tmp:
        trace = os.path.join(tmp, "trace.json")
        with _quiet_stderr(), profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
            fn()
        prof.export_chrome_trace(trace)
        with open(trace, encoding="utf-8") as handle:
            events = json.load(handle).get("traceEvents", [])
    totals = [e["args"].get("Total Allocated", 0) for e in events
              if e.get("name") == "[memory]" and e.get("args", {}).get("Device Type", 0) == 0]
    return int(max(totals, default=0))


@contextlib.contextmanager
def _quiet_stderr():
    """Silence the profiler's start/stop lines on fd 2 (they are not warnings)."""
    try:
        fd = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def _param_bytes(module: torch.nn.Module) -> int:
    return sum(p.numel() * p.element_size() for p in module.parameters()) + sum(
        b.numel() * b.element_size() for b in module.buffers())


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def profile_model(model, device: str | torch.device = "cpu", size: tuple[int, int] = (448, 640), batch: int = 1,
                  warmup: int | None = None, repeats: int | None = None, flow_iters: int | None = None,
                  precision: str = "fp32", measure_memory: bool = True, peak_gflops: float | None = None,
                  seed: int = 0, progress: Callable[[str], None] | None = None) -> ProfileReport:
    """Profile a `CUVO` model (weights do not matter; random ones are fine) -> `ProfileReport`.

    Defaults: warmup 1 / repeats 3 on the CPU, 10 / 50 on CUDA; `precision` "fp32"; "auto": bf16 where the device
    has native bf16 matrix units (`cuvo.models.flow.accelerate.resolve_precision`). SEA-RAFT runs through
    the inference engine (`accelerate`), as the runner runs it. `progress`, when given, receives one line as
    each phase starts (a CPU profile takes tens of seconds).
    """
    from cuvo.models.flow.accelerate import resolve_precision

    say = progress or (lambda message: None)
    from cuvo.models.summary import model_summary
    from cuvo.vo.runner import resolve_device

    device = resolve_device(device)
    if batch < 1:
        raise UserError(f"batch must be at least 1, got {batch}")
    warmup = (10 if device.type == "cuda" else 1) if warmup is None else int(warmup)
    repeats = (50 if device.type == "cuda" else 3) if repeats is None else int(repeats)
    if repeats < 1 or warmup < 0:
        raise UserError(f"repeats must be >= 1 and warmup >= 0, got {repeats} and {warmup}")
    precision = resolve_precision(precision, device)
    iters = model.config.flow_iters if flow_iters is None else int(flow_iters)
    H, W = size
    model = model.to(device).eval()
    pose_net = model.pose_net

    summary = model_summary(model.config.variant, flow_variant=model.config.flow_variant, image_size=(H, W),
                            flow_iters=iters, pose_config=pose_net.config)

    say(f"{model.config.variant} model at {H}x{W}, batch {batch}, {iters} flow iterations on {device}: "
        f"first forward pass")
    generator = torch.Generator().manual_seed(seed)
    image0 = (torch.rand(batch, 3, H, W, generator=generator) * 255).to(device)
    image1 = (torch.rand(batch, 3, H, W, generator=generator) * 255).to(device)
    intrinsics = torch.tensor([[0.8 * W, 0.8 * W, (W - 1) / 2, (H - 1) / 2]] * batch, dtype=torch.float64, device=device)

    # SEA-RAFT as CUVO runs it: only the last iteration upsampled (`all_flows=False`)
    def encode(image):
        return model.encode(image, iters, precision)

    def flow(first, second):
        return model.flow(first, second, iters, all_flows=False, precision=precision)

    with torch.inference_mode():
        frame0 = encode(image0)
        flow_out = flow(frame0, encode(image1))

    def run_flow():
        with torch.inference_mode():
            flow(encode(image0), encode(image1))

    def run_flow_sequence():  # one new frame: encode it, then the pair with the previous frame's encoding
        with torch.inference_mode():
            flow(frame0, encode(image1))

    def run_pose():
        with torch.inference_mode():
            model.pose_from_flow(flow_out, intrinsics, precision)

    def run_total():
        with torch.inference_mode():
            model(image0, image1, intrinsics.float(), precision=precision)

    flow_params, pose_params = _count(model.flow_net), _count(pose_net)
    # official formulation's count (the `meta` device), like the other rows: the fast paths execute fewer
    fnet_flops = summary["flow_feature_encoder_flops"] * batch if iters > 0 else None
    specs = [
        ("Flow", run_flow, flow_params, summary["flow_flops"] * batch, _param_bytes(model.flow_net)),
        ("Flow (sequence)", run_flow_sequence, flow_params,
         None if fnet_flops is None else summary["flow_flops"] * batch - fnet_flops, _param_bytes(model.flow_net)),
        ("Pose", run_pose, pose_params, summary["pose_flops"] * batch, _param_bytes(pose_net)),
        ("Total", run_total, flow_params + pose_params, summary["total_flops"] * batch, _param_bytes(model)),
    ]
    rows = []
    for k, (name, fn, params, flops, weight_bytes) in enumerate(specs, 1):
        say(f"[{k}/{len(specs)}] {name}: {warmup} warm-up + {repeats} timed runs"
            + (", then peak memory" if measure_memory else ""))
        times = [1000.0 * t for t in time_calls(fn, device, warmup, repeats)]
        memory = weight_bytes + peak_extra_memory(fn, device) if measure_memory else None
        rows.append(ComponentProfile(name, params, flops, statistics.median(times) / batch,
                                     [t / batch for t in times], memory))
    return ProfileReport(
        device=str(device), device_name=device_name(device), variant=model.config.variant,
        flow_variant=model.config.flow_variant, size=(H, W), batch=batch, flow_iters=iters, precision=precision,
        threads=torch.get_num_threads(), warmup=warmup, repeats=repeats, rows=rows, peak_gflops=peak_gflops,
    )


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{name} ({os.cpu_count()} logical CPUs, {torch.get_num_threads()} threads)"


# -- formatting ---------------------------------------------------------------------------------------


def _fmt(value, spec: str, missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


def format_table(report: ProfileReport, paper: bool = True) -> str:
    """Markdown table in Table V's layout (Params, memory, FLOPs, FPS) plus latency and GMAC columns."""
    mem = "GPU (GB)" if report.device.startswith("cuda") else "Memory (GB)"
    header = f"| CUVO ({report.variant}) | Params (M) | {mem} | FLOPs (G) | GMAC | Latency (ms) | FPS |"
    if report.peak_gflops:
        header += " % of peak |"
    lines = [
        f"Resource profile: {report.device_name}, {report.device}, input {report.size[0]}x{report.size[1]}, batch "
        f"{report.batch}, SEA-RAFT-{report.flow_variant} {report.flow_iters} iters, "
        f"{report.precision}, median of {report.repeats} runs",
        "",
        header,
        "|" + "---|" * (header.count("|") - 1),
    ]
    for r in report.rows:
        line = (f"| {r.name} | {r.params / 1e6:.2f} | {_fmt(r.peak_memory_bytes and r.peak_memory_bytes / 1e9, '.2f')} | "
                f"{_fmt(r.flops and r.flops / 1e9, '.2f')} | {_fmt(r.flops and r.flops / 2e9, '.2f')} | "
                f"{_fmt(r.latency_ms, '.1f')} | {_fmt(r.fps, '.2f')} |")
        if report.peak_gflops:
            frac = r.achieved_gflops / report.peak_gflops if r.achieved_gflops else None
            line += f" {_fmt(frac and 100 * frac, '.1f')} |"
        lines.append(line)
    if paper:
        p = PAPER_TABLE_V
        lines += [
            "",
            "Paper (Table V, RTX 4090; its FLOPs are multiply-adds, compare with GMAC): "
            f"Flow {p['Flow']['params_m']} M / {p['Flow']['memory_gb']} GB / {p['Flow']['gflops']} G; "
            f"Pose {p['Pose']['params_m']} M / {p['Pose']['memory_gb']} GB / {p['Pose']['gflops']} G; "
            f"Total {p['Total']['params_m']} M / {p['Total']['memory_gb']} GB / {p['Total']['gflops']} G, "
            f"{p['Total']['fps']} FPS.",
        ]
    if report.peak_gflops:
        lines.append(f"Machine peak (float32 matmul): {report.peak_gflops:.1f} GFLOP/s.")
    return "\n".join(lines)
