"""The `cuvo` command: a thin dispatcher over one module per subcommand.

Each subcommand module in `cuvo.cli` defines `register(subparsers)` and a `run(args) -> int`. User mistakes
(`cuvo.errors.UserError`) print one line and exit 1; so do the input problems that surface as Python errors
wherever a file is read or written (`user_error_line`: a file that is not UTF-8 text, a path under a regular
file, a folder where a file is expected, no permission). A closed stdout (`cuvo data list | head -1`) ends the
command quietly with status 141, as SIGPIPE would. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import os
import re
import sys
import warnings
from pathlib import PurePath

# subcommand name -> module under cuvo.cli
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


class OneLineParser(argparse.ArgumentParser):
    """argparse with a usage error as one line, `cuvo CMD: error: ... (see cuvo CMD --help)`, exit 2 (the usage
    text itself is one `--help` away; subparsers inherit the class)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from cuvo import __version__

    parser = OneLineParser(prog="cuvo", description="CUVO learned monocular visual odometry")
    parser.add_argument("--version", action="version", version=f"cuvo {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in SUBCOMMANDS.values():
        importlib.import_module(module_name).register(subparsers)
    return parser


BROKEN_PIPE_STATUS = 141
"""Exit status when stdout closes early (128 + SIGPIPE, what a shell reports for a command killed by it)."""
_PATH_ERRORS = (NotADirectoryError, IsADirectoryError, FileExistsError, PermissionError)


def _decoded_file(tb) -> str | None:
    """The file being decoded when a `UnicodeDecodeError` was raised: the innermost frame's open text file
    (`open(...).read()`, `Path.read_text`, a YAML reader's stream), else its `path` variable."""
    frames = []
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    for frame in reversed(frames):
        for value in frame.f_locals.values():
            stream = getattr(value, "stream", value)  # yaml's Reader keeps the file as .stream
            if isinstance(stream, io.TextIOWrapper) and isinstance(stream.name, str):
                return stream.name
    for frame in reversed(frames):
        value = frame.f_locals.get("path")
        if isinstance(value, (str, PurePath)):
            return str(value)
    return None


def one_line(message: str) -> str:
    """A message as one line: a multi-line one (a YAML parser's report, an expected layout) joined with spaces."""
    return " ".join(line.strip() for line in message.splitlines() if line.strip())


def user_error_line(exc: BaseException) -> str | None:
    """One line for a Python error that is the user's input, not a bug; None for anything else."""
    if isinstance(exc, UnicodeDecodeError):
        where = _decoded_file(exc.__traceback__) or "a file"
        return (f"{where}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                f"expected a text file")
    if isinstance(exc, _PATH_ERRORS) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return None


def _quiet_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail on the closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, io.UnsupportedOperation):
        pass  # stdout is not a file descriptor (captured in-process): nothing to flush later


_NEGATIVE_VALUE = re.compile(r"^-[0-9.]")


def _join_negative_values(argv: list[str]) -> list[str]:
    """`--intrinsics -707,707,...` -> `--intrinsics=-707,707,...`: argparse takes a value that starts with '-'
    for an option unless it is a plain negative number, so the option would lack its value."""
    joined = []
    for token in argv:
        previous = joined[-1] if joined else ""
        if _NEGATIVE_VALUE.match(token) and previous.startswith("--") and "=" not in previous and previous != "--":
            joined[-1] = f"{previous}={token}"
        else:
            joined.append(token)
    return joined


@contextlib.contextmanager
def _one_line_warnings(command: str):
    """Show each warning as one line `cuvo COMMAND: warning: ...` (not Python's file:line and source line)."""
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"cuvo {command}: warning: {message}", file=sys.stderr if file is None else file)

    saved = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = saved


def main(argv: list[str] | None = None) -> int:
    from cuvo.errors import UserError

    parser = build_parser()
    args, extras = parser.parse_known_args(_join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    if extras:  # said by the subcommand, whose --help lists what it takes
        prog = f"cuvo {args.command}" if getattr(args, "command", None) else "cuvo"
        parser.exit(2, f"{prog}: error: unrecognized arguments: {' '.join(extras)} (see {prog} --help)\n")
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    from cuvo.allocator import keep_freed_memory

    keep_freed_memory()  # reuse freed tensor memory: CPU inference without per-tensor page faults
    try:
        with _one_line_warnings(args.command):
            status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe is reported here, not at exit
        return status
    except UserError as exc:
        print(f"cuvo {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        _quiet_stdout()
        return BROKEN_PIPE_STATUS
    except (UnicodeDecodeError, *_PATH_ERRORS) as exc:
        line = user_error_line(exc)
        if line is None:
            raise
        print(f"cuvo {args.command}: error: {line}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"cuvo {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
