"""The model options that `cuvo run`, `cuvo demo` and `cuvo export` share (--weights, --flow-weights, --threads;
--device, --precision, --refine, --flow where the model runs), and the model they name."""

from __future__ import annotations

import argparse

from cuvo.cli.argtypes import positive_int
from cuvo.errors import UserError


def add_model_arguments(p: argparse.ArgumentParser, default_weights: str | None = "cuvo_synthetic",
                        runtime: bool = True) -> None:
    """--weights / --flow-weights / --threads and friends, shared by run, demo and export; with `runtime`, also
    how the model runs (--device, --precision, --refine), which `cuvo export` has no use for."""
    p.add_argument("--weights", default=default_weights, metavar="NAME|PATH",
                   help="bundled weights name (default: %(default)s) or a CUVO checkpoint (.safetensors)")
    p.add_argument("--flow-weights", default=None, metavar="PATH",
                   help="official SEA-RAFT weights (.pth or HF model.safetensors) replacing the checkpoint's flow network")
    p.add_argument("--weights-sha256", default=None, metavar="HEX", help="refuse a --weights file with another sha256")
    p.add_argument("--threads", type=positive_int, default=None, metavar="N",
                   help="CPU threads for PyTorch (default: the cores idle at start, so that a busy machine does "
                        "not stall every parallel step)")
    p.add_argument("--variant", default=None, help=argparse.SUPPRESS)  # for --weights random
    if not runtime:
        return
    from cuvo.models.flow.accelerate.precision import DEFAULT_PRECISION, PRECISIONS

    p.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default: cpu)")
    p.add_argument("--precision", choices=PRECISIONS, default=DEFAULT_PRECISION,
                   help="networks' matrix work: fp32 (default: the same result on every CPU), bf16 (faster on "
                        "AMX / AVX-512-BF16 CPUs and CUDA, slightly different numbers) or auto (bf16 where the "
                        "device has native bf16 matrix units, else fp32)")
    p.add_argument("--refine", action="store_true",
                   help="beyond the paper: refine each pair's pose on the dense flow, weighted by the flow "
                        "uncertainty (robust epipolar fit started from the network's pose); off = pure CUVO")


def add_flow_arguments(p: argparse.ArgumentParser) -> None:
    """--flow / --dis-preset: where each pair's flow comes from (`cuvo.vo.flow_source`)."""
    from cuvo.vo.dis import PRESETS
    from cuvo.vo.flow_source import FLOW_SOURCES

    p.add_argument("--flow", choices=FLOW_SOURCES, default="model",
                   help="each pair's flow: the model's SEA-RAFT (model, default: the paper's CUVO) or, beyond the "
                        "paper, OpenCV's DIS (dis: no flow weights needed; the pose network then runs without "
                        "SEA-RAFT's context and uncertainty, and uncertainty.txt holds NaN)")
    p.add_argument("--dis-preset", choices=tuple(PRESETS), default=None,
                   help="DIS preset with --flow dis (default: ultrafast)")


def flow_options(args) -> dict:
    """`RunOptions` fields `flow` and `dis_preset` from --flow / --dis-preset, with one-line errors for options that
    do not apply."""
    flow = getattr(args, "flow", "model")
    preset = getattr(args, "dis_preset", None)
    if flow == "model":
        if preset is not None:
            raise UserError("--dis-preset applies to --flow dis")
        return {"flow": "model"}
    for option, value in (("--flow-weights", getattr(args, "flow_weights", None)),
                          ("--flow-iters", getattr(args, "flow_iters", None))):
        if value is not None:
            raise UserError(f"{option} applies to --flow model (SEA-RAFT); --flow dis does not use it")
    return {"flow": flow, "dis_preset": preset or "ultrafast"}


def build_model(args):
    """The CUVO model from --weights/--flow-weights (with --variant for `random`)."""
    import torch

    from cuvo.weights.checkpoint import RANDOM, load_cuvo

    apply_threads(args.threads)
    config = None
    if getattr(args, "variant", None):
        from cuvo.models.cuvo import CUVOConfig

        if str(args.weights) != RANDOM:
            raise UserError("--variant only applies to --weights random (a checkpoint stores its own variant)")
        config = CUVOConfig(variant=args.variant)
    return load_cuvo(args.weights, flow_weights=args.flow_weights, expected_sha256=args.weights_sha256, config=config)


def apply_threads(threads: int | None) -> int:
    """Set PyTorch's CPU threads: `threads`, or `cuvo.cpu_threads.default_threads()` (the idle cores). Returns
    the count."""
    import torch

    from cuvo.cpu_threads import default_threads

    count = int(threads) if threads else default_threads()
    torch.set_num_threads(count)
    return count
