"""`cuvo export`: the pose network and the full model as ONNX or TorchScript at one fixed size (docs/export.md)."""

from __future__ import annotations

import sys

from cuvo.cli.argtypes import nonneg_int


def register(subparsers) -> None:
    from cuvo.cli.argtypes import parse_size
    from cuvo.cli.model_args import add_model_arguments

    p = subparsers.add_parser(
        "export",
        help="export the pose network and the full model to ONNX or TorchScript",
        description=("Write the pose network (pose_net.*) and SEA-RAFT + pose network (cuvo.*) as ONNX or "
                     "TorchScript graphs at one fixed input size, check each file against eager PyTorch on an "
                     "example pair, and record inputs, outputs and the differences in export.json. "
                     "See docs/export.md for what is not in the graphs."),
    )
    add_model_arguments(p, runtime=False)  # graphs are written on the CPU in float32
    p.add_argument("--format", required=True, choices=("onnx", "torchscript"), help="graph format")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--part", choices=("pose", "full", "both"), default="both",
                   help="pose network, full model, or both (default)")
    p.add_argument("--size", type=parse_size, default=None, metavar="HxW",
                   help="flow-network input size (default: the size the weights were trained at)")
    p.add_argument("--flow-iters", type=nonneg_int, default=None, metavar="N", help="SEA-RAFT iterations (default: model's)")
    p.add_argument("--no-check", action="store_true", help="do not compare the files with eager PyTorch")
    p.add_argument("--overwrite", action="store_true", help="replace existing files in --out")
    p.set_defaults(func=run)


def run(args) -> int:
    from cuvo.cli.model_args import build_model
    from cuvo.export.graphs import PARTS, graph_specs
    from cuvo.export.writers import export_graphs

    model = build_model(args)
    from cuvo.models.provenance import network_size, weights_record

    info = weights_record(model).to_json()
    size = args.size or network_size(model)
    parts = PARTS if args.part == "both" else (args.part,)
    specs = graph_specs(model, parts, size=size, flow_iters=args.flow_iters)
    record = export_graphs(specs, args.format, args.out, check=not args.no_check, overwrite=args.overwrite,
                           metadata={"weights": info, "variant": model.config.variant, "network_size": list(size),
                                     "flow_iters": args.flow_iters if args.flow_iters is not None
                                     else model.config.flow_iters},
                           progress=lambda text: print(text, file=sys.stderr, flush=True))
    for name, graph in record["graphs"].items():
        check = graph.get("check_against_eager")
        diff = (" max |file - eager|: " + ", ".join(f"{k} {v['max_abs']:.2e}" for k, v in check.items())) if check else ""
        print(f"{name}: {args.out}/{graph['file']}{diff}")
    return 0
