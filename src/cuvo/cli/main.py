"""The `cuvo` command: a thin dispatcher over one module per subcommand.

Each subcommand module in `cuvo.cli` defines `register(subparsers)` and a `run(args) -> int`. User mistakes
(`cuvo.errors.UserError`) print one line and exit 1; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand name -> module under cuvo.cli; a module that is not there yet is simply not offered.
SUBCOMMANDS = {
    "eval": "cuvo.cli.eval_cmd",
    "synth": "cuvo.cli.synth_cmd",
    "data": "cuvo.cli.data_cmd",
    "run": "cuvo.cli.run_cmd",
    "train": "cuvo.cli.train_cmd",
    "profile": "cuvo.cli.profile_cmd",
    "demo": "cuvo.cli.demo_cmd",
    "report": "cuvo.cli.report_cmd",
    "experiment": "cuvo.cli.experiment_cmd",
    "export": "cuvo.cli.export_cmd",
}


def build_parser() -> argparse.ArgumentParser:
    from cuvo import __version__

    parser = argparse.ArgumentParser(prog="cuvo", description="CUVO learned monocular visual odometry")
    parser.add_argument("--version", action="version", version=f"cuvo {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in SUBCOMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                continue
            raise
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    from cuvo.errors import UserError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    from cuvo.allocator import keep_freed_memory

    keep_freed_memory()  # reuse freed tensor memory: CPU inference without per-tensor page faults
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"cuvo {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"cuvo {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
