"""Output folders that never lose a user's file: the one policy of every command that writes a folder.

A command names the entries it owns at the top of its output folder (`owned`, e.g. `trajectory.txt`,
`run.json`). `prepare_output_dir`:

- refuses a path that exists as a file or lies under a regular file;
- refuses a folder that already holds anything unless `overwrite=True` (the CLI's `--overwrite`);
- with `overwrite=True` removes the owned entries that exist (the stale outputs of an earlier run, also those
  this run will not write again, such as a KITTI run's `times.txt` before a TUM run) and keeps everything else;
- creates the folder and checks that files can be written in it.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

from cuvo.errors import UserError


def _blocking_file(path: Path) -> Path | None:
    """The first ancestor of `path` that exists and is not a folder (so `path` cannot be created), or None."""
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            return parent
    return None


def check_output_dir(out_dir: str | Path) -> Path:
    """Create `out_dir` (and parents) if needed and check that files can be written in it.

    Raises `UserError` (one line) when it exists as a file, lies under a file, cannot be created, or is not
    writable. Says nothing about what the folder already holds (see `prepare_output_dir`).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: output path exists and is not a folder")
    blocker = _blocking_file(out)
    if blocker is not None:
        raise UserError(f"{out}: cannot create the output folder ({blocker} is a file)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
    probe = out / f".cuvo-write-test-{os.getpid()}"
    try:
        with open(probe, "w") as handle:
            handle.write("ok")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"{out}: output folder is not writable ({exc.strerror or exc})") from None
    return out


def existing_entries(out_dir: str | Path) -> list[str]:
    """Sorted names in `out_dir` ([] when it does not exist or is not a folder)."""
    out = Path(out_dir)
    return sorted(p.name for p in out.iterdir()) if out.is_dir() else []


def refuse_non_empty(out_dir: str | Path, command: str) -> None:
    """Raise `UserError` when `out_dir` holds anything (the check of `prepare_output_dir` without overwrite)."""
    names = existing_entries(out_dir)
    if names:
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise UserError(f"{out_dir}: output folder is not empty ({shown}); use --overwrite to replace what "
                        f"{command} wrote there (other files are kept)")


def remove_owned(out_dir: str | Path, owned: Iterable[str]) -> list[str]:
    """Remove the entries of `owned` that exist in `out_dir` (files, links or folders); returns their names."""
    out = Path(out_dir)
    removed = []
    for name in owned:
        if Path(name).name != name or name in ("", ".", ".."):
            raise ValueError(f"owned entries are names at the top of the folder, got {name!r}")
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()
        else:
            continue
        removed.append(name)
    return removed


def prepare_output_dir(out_dir: str | Path, owned: Iterable[str], overwrite: bool, command: str) -> Path:
    """Check, clear (only `owned`, only with `overwrite`) and create `out_dir`; see the module doc.

    Args:
        out_dir: the output folder.
        owned: names (at the top of `out_dir`) that `command` writes.
        overwrite: replace an earlier run's output instead of refusing a non-empty folder.
        command: e.g. "cuvo run", for the message.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: output path exists and is not a folder")
    if not overwrite:
        refuse_non_empty(out, command)
    elif out.is_dir():
        remove_owned(out, owned)
    return check_output_dir(out)
