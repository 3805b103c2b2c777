"""A resumable list of training runs: each run is a config + overrides, trained into `<out>/<name>/`; a run
whose folder already holds a finished `summary.json` is read back instead of trained again, so an
interrupted grid continues where it stopped."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

FINISHED = ("max_steps", "completed")
"""`summary.json` "stopped" values of a run that ran to its end."""


class RecordMismatch(ValueError):
    """A recorded run (`run_grid(recorded=...)`) that is not the grid's run of that name."""


@dataclass(frozen=True)
class GridRun:
    """One training run of a grid."""

    name: str
    """Folder name under the grid's output folder (unique in the grid)."""
    config: str
    """The YAML config (path) the run starts from."""
    overrides: tuple[str, ...] = ()
    """`KEY=VALUE` overrides applied to it (as `cuvo train` takes them)."""
    labels: dict = field(default_factory=dict)
    """What the run stands for in the tables (e.g. {"row": "hmirror", "pairs": 2000, "seed": 1})."""


def check_rows(rows, known) -> None:
    """Raise ValueError naming the first row that is not in `known`."""
    unknown = [r for r in rows if r not in known]
    if unknown:
        raise ValueError(f"unknown row {unknown[0]!r}; rows: {', '.join(known)}")


def size_grid(sizes, rows, seeds, row_overrides: dict, config: str | Path, common: tuple[str, ...] = (),
              steps: int | None = None, extra: tuple[str, ...] = ()) -> list[GridRun]:
    """One run per (training pairs, row, seed), named `<row>_<pairs>_s<seed>`: `common`, the row's overrides
    (`row_overrides[row]`), `data.train.pairs`, the seed, the steps if given, then `extra`."""
    check_rows(rows, row_overrides)
    runs = []
    for pairs in sizes:
        for row in rows:
            for seed in seeds:
                overrides = (*common, *row_overrides[row], f"data.train.pairs={int(pairs)}", f"seed={int(seed)}")
                if steps is not None:
                    overrides += (f"trainer.max_steps={int(steps)}",)
                runs.append(GridRun(name=f"{row}_{int(pairs)}_s{int(seed)}", config=str(config),
                                    overrides=overrides + tuple(extra),
                                    labels={"row": row, "pairs": int(pairs), "seed": int(seed)}))
    return runs


def read_finished(run_dir: Path) -> dict | None:
    """The `summary.json` of a finished run in `run_dir`, else None."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return summary if summary.get("stopped") in FINISHED else None


def run_grid(runs: Sequence[GridRun], out_dir: str | Path, train: Callable | None = None,
             log: Callable[[str], None] = print, train_missing: bool = True, revalidate: bool = False,
             recorded: Sequence[dict] = ()) -> list[dict]:
    """Train every run not finished yet (`train_missing=False`: leave them out); returns one record per
    finished run: its labels, overrides, the final validation metrics ("val"), the final training metrics
    ("train") and the wall time of the training ("seconds", None for a run read back). With `revalidate`,
    "val" is recomputed from each run's final checkpoint with the current metric code
    (`cuvo.train.revalidate.revalidate_run`, cached in the run folder).

    `recorded`: records of earlier `results.json` files (e.g. cells trained on other machines). A run with no
    finished folder but a recorded record is taken from it, not trained (a finished folder wins; among
    recorded records the first). It must be this grid's run — the same labels and overrides, in any order —
    else `RecordMismatch` naming it, so that results of another setting are not mixed in."""
    if train is None:
        from cuvo.train.stage1 import train
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise ValueError("grid run names must be unique")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_name: dict[str, dict] = {}
    for record in recorded:
        by_name.setdefault(record.get("name"), record)
    records = []
    for k, run in enumerate(runs):
        run_dir = out_dir / run.name
        summary = read_finished(run_dir)
        seconds = None
        if summary is None and run.name in by_name:
            records.append(_checked_recorded(run, by_name[run.name]))
            log(f"[{k + 1}/{len(runs)}] {run.name}: recorded in a merged results file, taken from it")
            continue
        if summary is None and not train_missing:
            log(f"[{k + 1}/{len(runs)}] {run.name}: not run (left out)")
            continue
        if summary is None:
            log(f"[{k + 1}/{len(runs)}] {run.name}: training ({' '.join(run.overrides)})")
            start = time.perf_counter()
            train(run.config, list(run.overrides), run_dir=run_dir)
            seconds = time.perf_counter() - start
            summary = read_finished(run_dir)
            if summary is None:
                raise RuntimeError(f"{run_dir}: the run stopped before its end (see its summary.json)")
            log(f"[{k + 1}/{len(runs)}] {run.name}: done in {seconds:.0f} s, val loss {summary['val'].get('loss', float('nan')):.4f}")
        else:
            log(f"[{k + 1}/{len(runs)}] {run.name}: finished before, read back")
        val = summary.get("val", {})
        if revalidate:
            from cuvo.train.revalidate import revalidate_run

            val = revalidate_run(run_dir)
        records.append({"name": run.name, "labels": dict(run.labels), "overrides": list(run.overrides),
                        "val": val, "train": summary.get("train", {}), "seconds": seconds,
                        "step": summary.get("step")})
    return records


def _checked_recorded(run: GridRun, record: dict) -> dict:
    """`record` if it is `run`'s (same labels, same overrides in any order), else `RecordMismatch`."""
    overrides = record.get("overrides", [])
    if record.get("labels") != dict(run.labels) or sorted(overrides) != sorted(run.overrides):
        raise RecordMismatch(f"recorded run {run.name} was made with labels {record.get('labels')} and overrides "
                             f"{' '.join(overrides)!r}, this grid runs {dict(run.labels)} with "
                             f"{' '.join(run.overrides)!r}")
    return record
