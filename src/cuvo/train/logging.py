"""Metrics logging of a training run: TensorBoard, a CSV and a JSON-lines log, a progress bar.

Only rank 0 writes (the others get a `MetricsLogger(enabled=False)` that does nothing).

Files in the run folder:
- `metrics.csv`: long format `step,epoch,split,name,value,wall_time` (one row per value, so new metrics never
  break the header);
- `metrics.jsonl`: one JSON object per logging event `{"step", "epoch", "split", "time", <name>: value, ...}`;
- `tensorboard/`: event files (tags `<split>/<name>`), when the `tensorboard` package is installed: the
  scalars, images at validation (`log_images`, see `cuvo.train.visuals`) and the run's hyperparameters with
  the validation metrics they are judged by (`log_hparams`, TensorBoard's HPARAMS tab).

On resume (`resume_step`), rows logged after the checkpoint's step are dropped from both files first, so a run
that was killed and resumed has one row per (step, metric) — the same rows as an uninterrupted run.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path

CSV_HEADER = ("step", "epoch", "split", "name", "value", "wall_time")
HPARAM_METRICS = ("val/loss", "val/trans_dir_err_deg", "val/rot_err_deg", "val/ate")
"""The scalar tags TensorBoard's HPARAMS tab shows against the hyperparameters."""


def flatten_hparams(config: Mapping, prefix: str = "") -> dict[str, bool | int | float | str]:
    """A nested config dict -> {"trainer.batch_size": 8, ...}: numbers, booleans and strings as they are,
    anything else (lists, None) as its text, so TensorBoard can show every key."""
    flat: dict[str, bool | int | float | str] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_hparams(value, f"{name}."))
        elif isinstance(value, (bool, int, float, str)):
            flat[name] = value
        else:
            flat[name] = str(value)
    return flat


def _truncate_csv(path: Path, max_step: int) -> None:
    if not path.is_file():
        return
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        return
    kept = [rows[0]] + [r for r in rows[1:] if r and r[0].lstrip("-").isdigit() and int(r[0]) <= max_step]
    with open(path, "w", newline="") as handle:
        csv.writer(handle).writerows(kept)


def _truncate_jsonl(path: Path, max_step: int) -> None:
    if not path.is_file():
        return
    kept = []
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue  # a half-written last line of a killed run
        if int(record.get("step", 0)) <= max_step:
            kept.append(line)
    path.write_text("".join(f"{line}\n" for line in kept))


def _plain(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else str(value)


class MetricsLogger:
    """Writes scalar metrics to TensorBoard, `metrics.csv` and `metrics.jsonl` under `run_dir`."""

    def __init__(self, run_dir: str | Path, enabled: bool = True, tensorboard: bool = True,
                 resume_step: int | None = None):
        self.enabled = enabled
        self.run_dir = Path(run_dir)
        self._writer = None
        self._csv = None
        self._jsonl = None
        if not enabled:
            return
        self.run_dir.mkdir(parents=True, exist_ok=True)
        csv_path, jsonl_path = self.run_dir / "metrics.csv", self.run_dir / "metrics.jsonl"
        if resume_step is not None:
            _truncate_csv(csv_path, resume_step)
            _truncate_jsonl(jsonl_path, resume_step)
        new_csv = not csv_path.is_file() or csv_path.stat().st_size == 0
        self._csv_handle = open(csv_path, "a", newline="")
        self._csv = csv.writer(self._csv_handle)
        if new_csv:
            self._csv.writerow(CSV_HEADER)
        self._jsonl = open(jsonl_path, "a")
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is an optional dependency
                self._writer = None
            else:
                self._writer = SummaryWriter(str(self.run_dir / "tensorboard"),
                                             purge_step=resume_step + 1 if resume_step is not None else None)

    def log(self, step: int, metrics: Mapping[str, float], split: str = "train", epoch: int | None = None) -> None:
        """Record `metrics` (name -> scalar) at `step` under `split` ("train", "val", ...)."""
        if not self.enabled or not metrics:
            return
        now = time.time()
        record = {"step": int(step), "epoch": epoch, "split": split, "time": round(now, 3)}
        for name, value in metrics.items():
            plain = _plain(value)
            if plain is None:
                continue
            record[name] = plain
            self._csv.writerow([int(step), "" if epoch is None else epoch, split, name, plain, f"{now:.3f}"])
            if self._writer is not None and isinstance(plain, float):
                self._writer.add_scalar(f"{split}/{name}", plain, int(step))
        self._jsonl.write(json.dumps(record) + "\n")
        self.flush()

    @property
    def writes_tensorboard(self) -> bool:
        """True when TensorBoard event files are written (images are only made then)."""
        return self.enabled and self._writer is not None

    def log_images(self, step: int, images: Mapping, split: str = "val") -> None:
        """(H,W,3) uint8 images ({name: image}) in TensorBoard under `<split>/<name>` at `step`."""
        if not self.writes_tensorboard or not images:
            return
        for name, image in images.items():
            self._writer.add_image(f"{split}/{name}", image, int(step), dataformats="HWC")
        self._writer.flush()

    def log_hparams(self, hparams: Mapping, metrics: tuple[str, ...] = HPARAM_METRICS) -> None:
        """The run's hyperparameters (flat {name: bool|int|float|str}, see `flatten_hparams`) for TensorBoard's
        HPARAMS tab, judged by the scalar tags `metrics`. Written into the run's own event files (not a
        sub-run as `SummaryWriter.add_hparams` does), once per fresh run."""
        if not self.writes_tensorboard:
            return
        from torch.utils.tensorboard.summary import hparams as hparams_summaries

        writer = self._writer._get_file_writer()
        for summary in hparams_summaries(dict(hparams), {tag: 0.0 for tag in metrics}):
            writer.add_summary(summary)
        self._writer.flush()

    def log_text(self, tag: str, text: str, step: int = 0) -> None:
        """A text note (the resolved config, a warning) in TensorBoard."""
        if self.enabled and self._writer is not None:
            self._writer.add_text(tag, text, step)

    def flush(self) -> None:
        if not self.enabled:
            return
        self._csv_handle.flush()
        self._jsonl.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        self.flush()
        self._csv_handle.close()
        self._jsonl.close()
        if self._writer is not None:
            self._writer.close()
        self.enabled = False


def read_metrics(run_dir: str | Path, split: str | None = None, name: str | None = None) -> list[dict]:
    """Rows of `metrics.csv` as dicts (value as float, step as int), optionally filtered."""
    path = Path(run_dir) / "metrics.csv"
    out = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            if split is not None and row["split"] != split:
                continue
            if name is not None and row["name"] != name:
                continue
            row["step"] = int(row["step"])
            try:
                row["value"] = float(row["value"])
            except ValueError:
                pass
            out.append(row)
    return out


def metric_series(run_dir: str | Path, split: str, name: str) -> list[tuple[int, float]]:
    """[(step, value)] of one metric from `metrics.csv`."""
    return [(r["step"], r["value"]) for r in read_metrics(run_dir, split, name)]


class Progress:
    """A tqdm progress bar over optimizer steps with samples/s, data-wait share and ETA (tqdm's own).

    `mode`: "auto" (a bar when stderr is a terminal, else plain lines), "on" (a bar), "off"; disabled on ranks
    other than 0. The plain lines (`desc: step N/TOTAL (P%), loss ..., ETA ...`) come at the first step, then
    at most every `interval` seconds, and at the last step, so a job without a terminal shows it is alive.
    """

    def __init__(self, total: int, initial: int = 0, mode: str = "auto", enabled: bool = True, desc: str = "train",
                 interval: float = 10.0):
        show = enabled and (mode == "on" or (mode == "auto" and sys.stderr.isatty()))
        self._bar = None
        self._lines = enabled and mode == "auto" and not show
        self.total, self.count, self.desc, self.interval = int(total), int(initial), desc, float(interval)
        self._start = time.perf_counter()
        self._initial = self.count
        self._last_line: float | None = None
        if show:
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=desc, unit="step", dynamic_ncols=True,
                             smoothing=0.1, file=sys.stderr)

    def update(self, n: int = 1, **postfix) -> None:
        self.count += n
        if self._lines:
            self._plain_line(postfix)
        if self._bar is None:
            return
        self._bar.update(n)
        if postfix:
            self._bar.set_postfix({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in postfix.items()},
                                  refresh=False)

    def _plain_line(self, postfix: dict) -> None:
        now = time.perf_counter()
        due = self._last_line is None or now - self._last_line >= self.interval or self.count >= self.total
        if not due:
            return
        self._last_line = now
        rate = (self.count - self._initial) / max(now - self._start, 1e-9)
        eta = (self.total - self.count) / rate if rate > 0 else float("nan")
        extra = "".join(f", {k} {v:.4g}" if isinstance(v, float) else f", {k} {v}" for k, v in postfix.items())
        print(f"{self.desc}: step {self.count}/{self.total} ({100 * self.count / max(self.total, 1):.0f}%)"
              f"{extra}, {rate:.3g} steps/s, ETA {_duration(eta)}", file=sys.stderr, flush=True)

    def write(self, message: str) -> None:
        """Print a line without breaking the bar."""
        if self._bar is not None:
            self._bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _duration(seconds: float) -> str:
    """12.3 -> "12 s", 754 -> "12 min 34 s", 7384 -> "2 h 03 min"; "?" when unknown."""
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"
