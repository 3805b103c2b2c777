"""Evaluation presets: one per results table of the paper (Tables I-IV), naming the datasets, the sequences,
the metrics, the protocols we report, and the paper's own numbers, so a table is reproduced in two commands:

    cuvo run --preset table1 --root DATA        # every sequence of the table, the model loaded once
    cuvo report tables --preset table1 --root DATA

`cuvo run` writes `cuvo-out/table1/<sequence>/` (`--out` changes the parent); `report tables` prints the
paper's row and column layout with the paper's rows beside ours, once per protocol, the protocol in the caption.

The paper does not say how its trajectories are aligned or scaled. We report both readings (`PROTOCOLS`):
`sim3` (Umeyama Sim(3) alignment of the unit-step trajectory, evo's `-as`) and TartanVO's (each step rescaled
to the ground-truth step length, then TartanVO's evaluator with scale). Dataset roots: `--root DATA` holds one
folder per dataset (`DATA/kitti`, `DATA/tum`, ... as `cuvo.data.roots.DEFAULT_FOLDERS` names them), or, for a
one-dataset table, may be that dataset's root itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cuvo.errors import UserError
from cuvo.report.tables import LAYOUTS, TableLayout, subset_layout


@dataclass(frozen=True)
class TablePart:
    """One dataset's columns in a paper table."""

    dataset: str
    """Adapter name (`cuvo.data.registry`)."""
    layout: TableLayout
    """The columns (sequence label, names that match it)."""
    per_sequence: bool = True
    """False: the paper prints only this dataset's average (ETH3D in Table IV); ours is shown per sequence
    in a second table."""


@dataclass(frozen=True)
class EvalPreset:
    """One paper table: what to run, what to compute, and the paper's numbers."""

    name: str
    """`table1` ... `table4`."""
    title: str
    """The paper's caption."""
    parts: tuple[TablePart, ...]
    """The datasets, in column order."""
    metrics: tuple[str, ...]
    """`cuvo.report.tables.METRICS` keys (Table III: t_rel and r_rel, one row each per method)."""
    paper: dict = field(default_factory=dict)
    """{metric: {method: [value per printed column ..., Avg ...]}}; None = not given (× or - in the paper).
    Printed columns: every column of each per-sequence part and its Avg, one Avg for the others."""
    note: str = ""
    """Open choices, printed under the table."""

    @property
    def datasets(self) -> list[str]:
        return [p.dataset for p in self.parts]

    def printed_columns(self) -> list[str]:
        """The paper's column headers (sequence labels and averages)."""
        cols: list[str] = []
        for part in self.parts:
            group = part.layout.group or part.dataset
            if part.per_sequence:
                cols += part.layout.labels
            cols.append("Avg" if len(self.parts) == 1 else f"{group} Avg")
        return cols


PROTOCOLS = (("sim3", "none"), ("tartanvo", "per-frame"))
"""(protocol, gt_scale) pairs reported for every table: Sim(3) alignment of the unit-step trajectory, and
TartanVO's (per-frame ground-truth step scale, then its evaluator)."""

_K = LAYOUTS["kitti"]

TABLE1 = EvalPreset(
    "table1", "Table I: KITTI odometry 00-10", (TablePart("kitti", _K),), ("ate",),
    {"ate": {
        "ORB-SLAM3": [6.77, None, 30.5, 1.04, 0.93, 5.54, 16.61, 9.7, 60.69, 7.89, 8.65, None],
        "LDSO": [9.32, 11.68, 31.98, 2.85, 1.22, 5.1, 13.55, 2.96, 129.02, 21.64, 17.36, 22.43],
        "DROID-SLAM": [92.1, 344.6, None, 2.38, 1.0, 118.5, 62.47, 21.78, 161.6, None, 118.7, None],
        "MambaVO++": [6.19, 8.04, 27.73, 1.94, 0.59, 3.05, 11.79, 1.7, 105.42, 63.24, 10.51, 21.84],
        "DROID-VO": [98.43, 84.2, 108.8, 2.58, 0.93, 59.27, 64.4, 24.2, 64.55, 71.8, 16.91, 54.19],
        "DPVO": [113.21, 12.69, 123.4, 2.09, 0.68, 58.96, 54.78, 19.26, 115.9, 75.1, 13.63, 53.61],
        "MambaVO": [112.39, 8.16, 93.78, 1.8, 0.66, 56.51, 57.19, 17.9, 116.01, 73.56, 14.37, 50.21],
        "TartanVO": [69.11, 53.19, 78.78, 2.7, 1.99, 55.18, 10.5, 13.87, 48.16, 27.93, 11.9, 33.94],
        "DytanVO": [43.14, 30.83, 64.94, 4.36, 1.05, 33.83, 21.85, 23.51, 30.43, 28.87, 10.5, 26.66],
        "CUVO": [37.61, 82.54, 44.9, 5.08, 1.41, 16.38, 26.93, 4.7, 38.56, 17.29, 5.96, 25.58],
        "CUVO-Full": [44.73, 69.92, 52.41, 2.82, 1.16, 23.9, 17.16, 6.07, 24.22, 14.38, 4.39, 23.74],
    }},
    "KITTI: the left colour camera (image_2) as the adapter reads it, ground truth of that camera.")

TABLE2 = EvalPreset(
    "table2", "Table II: TartanAir test set (ME000-MH007)",
    (TablePart("tartanair_test", LAYOUTS["tartanair"]),), ("ate",),
    {"ate": {
        "ORB-SLAM3": [13.61, 16.86, 20.57, 16.0, 22.27, 9.28, 21.61, 7.74, 15.44, 2.92, 13.51, 8.18, 2.59, 21.91,
                      11.7, 25.88, 14.38],
        "DSO": [9.65, 3.84, 12.2, 8.17, 9.27, 2.94, 8.15, 5.43, 9.92, 0.35, 7.96, 3.46, None, 12.58, 8.42, 7.5, None],
        "DROID-SLAM": [0.17, 0.06, 0.36, 0.87, 1.14, 0.13, 1.13, 0.06, 0.08, 0.05, 0.04, 0.02, 0.01, 0.68, 0.3, 0.07,
                       0.33],
        "MambaVO++": [None] * 8 + [0.12, 0.04, 0.02, 0.02, 0.37, 0.14, 0.05, 0.05, None],
        "DROID-VO": [0.22, 0.15, 0.24, 1.27, 1.04, 0.14, 1.32, 0.77, 0.32, 0.13, 0.08, 0.09, 1.52, 0.69, 0.39, 0.97,
                     0.58],
        "DPVO": [0.16, 0.11, 0.11, 0.66, 0.31, 0.14, 0.3, 0.13, 0.21, 0.04, 0.04, 0.08, 0.58, 0.17, 0.11, 0.15, 0.21],
        "MambaVO": [None] * 8 + [0.24, 0.02, 0.03, 0.02, 0.46, 0.18, 0.13, 0.05, None],
        "TartanVO": [27.3, 0.86, 0.64, 7.18, 2.02, 0.58, 4.12, 0.42, 2.12, 0.31, 1.28, 1.09, 0.99, 1.4, 1.74, 1.42,
                     3.34],
        "DytanVO": [25.95, 1.36, 1.17, 6.94, 2.75, 0.96, 4.46, 0.89, 5.1, 0.22, 1.62, 0.79, 1.29, 4.46, 2.06, 2.36,
                    3.9],
        "CUVO": [12.2, 0.42, 1.16, 6.12, 1.94, 0.61, 1.81, 0.44, 2.34, 0.17, 1.23, 0.59, 0.86, 2.37, 1.53,
                         1.67, 2.22],
        "CUVO-Full": [12.94, 0.52, 2.0, 4.55, 1.48, 0.59, 0.63, 0.65, 2.95, 0.62, 0.79, 0.84, 0.4, 0.69,
                              0.75, 1.46, 1.99],
    }})

TABLE3 = EvalPreset(
    "table3", "Table III: KITTI 06, 07, 09, 10, drift over segments of 100-800 m",
    (TablePart("kitti", subset_layout(_K, ["06", "07", "09", "10"])),), ("t_rel", "r_rel"),
    {"t_rel": {
        "ORB-SLAM3": [18.68, 10.96, 15.3, 3.71, 12.16], "MAS3R-SLAM": [125.99, 37.35, 84.14, 68.89, 79.09],
        "DROID-SLAM": [1.99, 7.46, 2.14, 3.09, 3.67], "DPVO": [23.93, 10.64, 17.23, 6.61, 14.6],
        "TartanVO": [4.72, 4.32, 6.0, 6.89, 5.48], "DytanVO": [4.7, 8.25, 6.97, 7.77, 6.92],
        "CUVO": [5.4, 2.87, 5.39, 5.27, 4.73], "CUVO-Full": [7.17, 3.58, 3.75, 3.09, 4.4],
    }, "r_rel": {
        "ORB-SLAM3": [0.26, 0.37, 0.26, 0.3, 0.3], "MAS3R-SLAM": [12.89, 39.13, 54.79, 47.09, 38.48],
        "DROID-SLAM": [2.96, 7.34, 3.78, 7.15, 5.31], "DPVO": [2.5, 3.11, 3.36, 3.86, 3.21],
        "TartanVO": [2.95, 3.41, 3.11, 2.73, 3.05], "DytanVO": [1.98, 3.24, 2.0, 1.88, 2.28],
        "CUVO": [2.84, 1.66, 2.38, 1.79, 2.17], "CUVO-Full": [3.12, 1.87, 2.28, 1.59, 2.21],
    }},
    "t_rel, r_rel: KITTI's segment drift (100-800 m); sequences shorter than 100 m give none.")

TABLE4 = EvalPreset(
    "table4", "Table IV: TUM-RGBD fr1 and ETH3D-SLAM",
    (TablePart("tum", LAYOUTS["tum"]), TablePart("eth3d", LAYOUTS["eth3d"], per_sequence=False)), ("ate",),
    {"ate": {
        "ORB-SLAM3": [None, 0.016, None, None, 0.038, None, None, None, 0.005, None, None],
        "DSO": [None, 0.405, 0.322, 0.041, 0.108, 0.8, None, None, 0.058, None, None],
        "DROID-SLAM": [0.111, 0.018, 0.042, 0.021, 0.016, 0.049, 0.026, 0.048, 0.012, 0.038, 0.01],
        "MambaVO++": [0.085, 0.016, 0.032, 0.027, 0.025, 0.056, 0.026, 0.029, 0.009, 0.034, None],
        "DROID-VO": [0.141, 0.064, 0.078, 0.063, 0.041, 0.393, 0.03, 0.221, 0.017, 0.116, 0.238],
        "DPVO": [0.156, 0.034, 0.05, 0.183, 0.034, 0.383, 0.038, 0.073, 0.012, 0.107, 0.203],
        "MambaVO": [0.108, 0.021, 0.037, 0.034, 0.022, 0.372, 0.031, 0.048, 0.013, 0.076, None],
        "TartanVO": [0.16, 0.478, 0.539, 0.348, 0.395, 0.417, 0.05, 0.329, 0.16, 0.32, 0.421],
        "DytanVO": [0.188, 0.159, 0.224, 0.191, 0.343, 0.53, 0.053, 0.508, 0.131, 0.259, 0.364],
        "CUVO": [0.206, 0.078, 0.106, 0.34, 0.207, 0.331, 0.075, 0.334, 0.061, 0.193, 0.375],
        "CUVO-Full": [0.186, 0.139, 0.092, 0.319, 0.126, 0.309, 0.046, 0.502, 0.071, 0.199, 0.215],
    }},
    "TUM: the fr1 sequences with the fr1 camera. ETH3D: \"training sequences from set 1\", read as the non-dark "
    "training sequences named *_1 (cuvo.report.tables.ETH3D_SET1); the paper prints only their average.")

PRESETS = {p.name: p for p in (TABLE1, TABLE2, TABLE3, TABLE4)}
"""The evaluation presets by name."""


def get_preset(name: str) -> EvalPreset:
    """The preset `table1` ... `table4` (also `I` ... `IV`, `Table II`)."""
    key = str(name).strip().lower().replace(" ", "")
    key = {"i": "table1", "ii": "table2", "iii": "table3", "iv": "table4"}.get(key.removeprefix("table"), key)
    if key.isdigit():
        key = f"table{key}"
    if key not in PRESETS:
        raise UserError(f"unknown evaluation preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[key]


def part_root(part: TablePart, root: str | Path | None, single: bool) -> Path:
    """The dataset root of one part: `ROOT/<dataset folder>` when it exists, else `ROOT` itself for a
    one-dataset table; without `root`, `CUVO_DATA_ROOT/<dataset folder>` (`cuvo.data.roots.dataset_root`)."""
    from cuvo.data.roots import DEFAULT_FOLDERS, dataset_root

    if root is None:
        return dataset_root(part.dataset)
    root = Path(root)
    sub = root / DEFAULT_FOLDERS.get(part.dataset, part.dataset)
    if sub.is_dir():
        return sub
    if single:
        return root
    raise UserError(f"{root}: no {sub.name}/ folder for {part.dataset} (a table with several datasets reads "
                    f"ROOT/{sub.name}, ROOT/...)")


def run_inputs(preset: EvalPreset, root: str | Path | None) -> tuple[list[tuple[str, str, Path]], list[str]]:
    """([(dataset, sequence, dataset root)] of the table's sequences present under the roots, [column labels
    not found]). A sequence is found by any of its column's names."""
    from cuvo.data import registry

    found, missing = [], []
    for part in preset.parts:
        proot = part_root(part, root, len(preset.parts) == 1)
        available = set(registry.get_adapter(part.dataset).list_sequences(proot))
        for label, names in part.layout.columns:
            name = next((n for n in (*names, label) if n in available), None)
            if name is None:
                missing.append(f"{part.dataset}:{label}")
            else:
                found.append((part.dataset, name, proot))
    return found, missing


def paper_rows(preset: EvalPreset, metric: str) -> dict[str, dict[str, float | None]]:
    """{method: {printed column: value}} of the paper's table for one metric."""
    columns = preset.printed_columns()
    rows = {}
    for method, values in preset.paper.get(metric, {}).items():
        if len(values) != len(columns):
            raise ValueError(f"{preset.name} {metric} {method}: {len(values)} values for {len(columns)} columns")
        rows[method] = dict(zip(columns, values))
    return rows


def _fmt(value: float | None, digits: int) -> str:
    return "×" if value is None else f"{value:.{digits}f}"


def preset_markdown(preset: EvalPreset, metric: str, part_tables: list, ours_label: str = "") -> str:
    """The paper's table for one metric and protocol: the paper's rows as printed, then ours (one row per
    method of `part_tables`, a `cuvo.report.tables.Table` per part, all under the same protocol), the
    protocol in the caption, and notes (partial / missing results, average-only parts per sequence)."""
    from cuvo.report.tables import METRICS, notes
    from cuvo.trajectory.protocols import PROTOCOL_DESCRIPTIONS

    if len(part_tables) != len(preset.parts):
        raise ValueError(f"{preset.name}: {len(part_tables)} tables for {len(preset.parts)} parts")
    columns = preset.printed_columns()
    first = part_tables[0]
    scale = (", each estimated step rescaled to the ground-truth step length first (TartanVO's protocol)"
             if first.gt_scale == "per-frame" else ", unit-length steps")
    digits = 3 if metric == "ate" and any(p.dataset in ("tum", "eth3d") for p in preset.parts) else 2
    caption = (f"**{preset.title}. {METRICS[metric][0]}. Protocol: {first.protocol} "
               f"({PROTOCOL_DESCRIPTIONS[first.protocol]}){scale}. Rows marked [paper] are the paper's "
               f"numbers as printed (the paper does not state its protocol); the others are ours.**")
    lines = [caption, "", "| Method | " + " | ".join(columns) + " |", "|" + "---|" * (len(columns) + 1)]
    for method, row in paper_rows(preset, metric).items():
        lines.append(f"| {method} [paper] | " + " | ".join("-" if row[c] is None else _fmt(row[c], digits)
                                                           for c in columns) + " |")
    methods = list(first.rows)
    digits += 1  # ours: one digit more than the paper prints
    extra = []
    for method in methods:
        cells = []
        for part, table in zip(preset.parts, part_tables):
            values = table.rows.get(method, {})
            if part.per_sequence:
                cells += [_fmt(values.get(c), digits) + ("†" if (method, c) in table.partial else "")
                          for c in table.columns]
                avg = table.average(method)
                cells.append("-" if avg is None else _fmt(avg, digits))
            else:
                avg = table.average(method, complete_only=False)
                n = sum(v is not None for v in values.values())
                cells.append("-" if avg is None else _fmt(avg, digits) + f" ({n}/{len(table.columns)})")
                if n:
                    found = ", ".join(f"{c} {_fmt(v, digits)}" for c, v in values.items() if v is not None)
                    extra.append(f"- {method} / {part.layout.group or part.dataset} per sequence: {found}")
        lines.append(f"| {method}{ours_label} | " + " | ".join(cells) + " |")
    if extra:
        lines += ["", "Averages over the sequences found (n/N):"] + extra
    for table in part_tables:
        lines += notes(table)
    lines += ["", "Paper rows: '-' = no number in the paper (× or - there). Ours: × = missing or failed; Avg over "
                  "all columns, '-' when one is missing (as in the paper). " + preset.note]
    return "\n".join(lines)
