"""`cuvo profile`: parameters, FLOPs, latency, FPS and peak memory of the flow network, the pose network and
the whole CUVO model, in the layout of the paper's Table V (markdown table + JSON)."""

from __future__ import annotations

import sys
from pathlib import Path

from cuvo.cli.argtypes import nonneg_int, positive_int
from cuvo.errors import UserError


def register(subparsers) -> None:
    from cuvo.cli.argtypes import parse_size
    from cuvo.models.flow.accelerate.precision import DEFAULT_PRECISION, PRECISIONS
    from cuvo.models.pose.config import VARIANTS

    p = subparsers.add_parser(
        "profile",
        help="parameters, FLOPs, latency/FPS and peak memory per sub-network (paper Table V)",
        description=("Profile CUVO's flow network, pose network and the whole model at the paper's sizes "
                     "(448x640 flow input, 112x160 pose input): parameters, FLOPs (torch.utils.flop_counter), "
                     "latency, FPS and peak memory, as a table in Table V's layout and as JSON. Weights do not "
                     "change the cost, so a random model is used unless --weights is given."),
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default: cpu)")
    p.add_argument("--variant", choices=VARIANTS, default="full", help="CUVO variant (Table VI; default full)")
    p.add_argument("--flow-variant", choices=("S", "M"), default="S", help="SEA-RAFT variant (default S)")
    p.add_argument("--weights", default=None, metavar="NAME|PATH", help="profile this checkpoint instead of a random model")
    p.add_argument("--size", type=parse_size, default=(448, 640), metavar="HxW", help="flow-network input (default 448x640)")
    p.add_argument("--batch", type=int, default=1, help="pairs per forward (default 1; latency is per pair)")
    p.add_argument("--flow-iters", type=nonneg_int, default=None, metavar="N", help="SEA-RAFT iterations (default 4)")
    p.add_argument("--warmup", type=nonneg_int, default=None, help="untimed runs first (default 1 CPU / 10 CUDA)")
    p.add_argument("--repeats", type=positive_int, default=None, help="timed runs (default 3 CPU / 50 CUDA)")
    p.add_argument("--precision", choices=PRECISIONS, default=DEFAULT_PRECISION,
                   help="matrix work: fp32 (default), bf16, or auto (bf16 where the device has native bf16 matrix "
                        "units: AMX / AVX-512-BF16 CPUs, CUDA; else fp32)")
    p.add_argument("--tune", action="store_true",
                   help="time SEA-RAFT's candidate paths for this precision and size on this machine, print them, "
                        "and profile with the fastest whose flow stays within the accuracy budget (cached per CPU, "
                        "torch version and size: cuvo.models.flow.accelerate.tune)")
    p.add_argument("--retune", action="store_true", help="with --tune: measure again instead of reading the cache")
    p.add_argument("--no-memory", action="store_true", help="skip the peak-memory measurement")
    p.add_argument("--threads", type=positive_int, default=None, help="CPU threads for PyTorch")
    p.add_argument("--json", metavar="FILE", default=None, help="write the profile as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    from cuvo.report.profile import format_table, profile_model
    from cuvo.weights.checkpoint import load_cuvo

    if args.batch < 1:
        raise UserError(f"--batch must be >= 1, got {args.batch}")
    from cuvo.cli.model_args import apply_threads

    apply_threads(args.threads)
    if args.weights:
        model = load_cuvo(args.weights)
    else:
        from cuvo.models.cuvo import CUVOConfig

        model = load_cuvo("random", config=CUVOConfig(variant=args.variant, flow_variant=args.flow_variant))
    from cuvo.vo.runner import check_network_size

    check_network_size(model, args.size)
    if args.retune and not args.tune:
        raise UserError("--retune goes with --tune")
    if args.tune:
        _tune(model, args)
    report = profile_model(model, device=args.device, size=args.size, batch=args.batch, warmup=args.warmup,
                           repeats=args.repeats, flow_iters=args.flow_iters, precision=args.precision,
                           measure_memory=not args.no_memory,
                           progress=None if args.quiet else lambda line: print(f"cuvo profile: {line}",
                                                                              file=sys.stderr, flush=True))
    print(format_table(report))
    if args.json:
        path = Path(args.json)
        try:
            path.write_text(report.to_json() + "\n")
        except OSError as exc:
            raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None
        print(f"json -> {path}")
    return 0


def _tune(model, args) -> None:
    """Measure (or read) the SEA-RAFT path for --precision at --size and make the model use it."""
    from cuvo.models.flow.accelerate import resolve_precision
    from cuvo.models.flow.accelerate.tune import format_report, tune
    from cuvo.vo.runner import resolve_device

    device = resolve_device(args.device)
    precision = resolve_precision(args.precision, device)
    model.to(device).eval()
    iters = model.config.flow_iters if args.flow_iters is None else args.flow_iters
    if not args.quiet:
        print(f"cuvo profile: tuning SEA-RAFT paths for {precision} at {args.size[0]}x{args.size[1]}",
              file=sys.stderr, flush=True)
    from cuvo.report.timing import time_calls

    def timer(path, step) -> float:  # best of 2 after a warm-up: the paths differ by tens of percent
        return min(time_calls(step, device, warmup=1, repeats=2))

    choice = tune(model.flow_net, precision, tuple(args.size), iters, timer, retune=args.retune)
    print(format_report(choice))
    model.use_engine_path(precision, choice.path)
