"""Grid records -> mean ± std tables (markdown) and Fig. 10-like plots. Math on records only, no training."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def aggregate(records: Sequence[dict], metric: str, by: tuple[str, str] = ("row", "pairs")) -> dict:
    """{(row, pairs): {"mean", "std", "n", "values"}} of `record["val"][metric]` over seeds (std: sample
    standard deviation, ddof 1; 0 for a single seed). Records without the metric are left out."""
    groups: dict[tuple, list[float]] = defaultdict(list)
    for r in records:
        value = r.get("val", {}).get(metric)
        if value is None or not math.isfinite(float(value)):
            continue
        groups[tuple(r["labels"][k] for k in by)].append(float(value))
    out = {}
    for key, values in groups.items():
        arr = np.asarray(values)
        out[key] = {"mean": float(arr.mean()), "std": float(arr.std(ddof=1)) if len(arr) > 1 else 0.0,
                    "n": len(arr), "values": values}
    return out


def relative_change(stats: dict, row: str, reference: str = "none") -> dict:
    """{pairs: mean(row) / mean(reference) - 1} where both exist."""
    out = {}
    for (r, pairs), s in stats.items():
        ref = stats.get((reference, pairs))
        if r == row and ref and ref["mean"] != 0:
            out[pairs] = s["mean"] / ref["mean"] - 1.0
    return out


def markdown_table(stats: dict, rows: Sequence[str], sizes: Sequence[int], labels: dict | None = None,
                   digits: int = 4, reference: str | None = "none", columns: dict | None = None,
                   ran: set | None = None) -> str:
    """Rows = strategies, columns = training pairs (headers `columns[size]`, default "N pairs"), cells
    `mean ± std (n)` and, with `reference`, the change of the mean against that row in the same column.
    A cell without stats reads "not run", or "not measured" when it is in `ran` (the (row, pairs) cells that
    have runs: their records lack this metric)."""
    labels = labels or {}
    columns = columns or {}
    head = "| strategy | " + " | ".join(columns.get(s, f"{int(s):,} pairs") for s in sizes) + " |"
    lines = [head, "|---|" + "---|" * len(sizes)]
    for row in rows:
        cells = []
        for pairs in sizes:
            s = stats.get((row, pairs))
            if s is None:
                cells.append("not measured" if ran and (row, pairs) in ran else "not run")
                continue
            cell = f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f} ({s['n']})"
            ref = stats.get((reference, pairs)) if reference else None
            if ref and row != reference and ref["mean"]:
                cell += f", {100 * (s['mean'] / ref['mean'] - 1):+.0f} %"
            cells.append(cell)
        lines.append(f"| {labels.get(row, row)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_metric(path, stats: dict, rows: Sequence[str], sizes: Sequence[int], ylabel: str,
                labels: dict | None = None, title: str | None = None) -> Path:
    """Fig. 10-like: the metric against training pairs (log axis), one line per strategy, error bars = std."""
    from cuvo.report.figures import pyplot, save_figure

    plt = pyplot()
    labels = labels or {}
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for row in rows:
        xs = [p for p in sizes if (row, p) in stats]
        if not xs:
            continue
        ys = [stats[(row, p)]["mean"] for p in xs]
        es = [stats[(row, p)]["std"] for p in xs]
        ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=labels.get(row, row))
    ax.set_xscale("log")
    ax.minorticks_off()  # only the data sizes are labelled
    ax.set_xticks(list(sizes))
    ax.set_xticklabels([f"{int(s):,}" for s in sizes])
    ax.set_xlabel("training pairs")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)
