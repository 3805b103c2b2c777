"""Multi-sequence evaluation tables in the layout of the paper's Tables I (KITTI 00-10), II (TartanAir test
ME000-MH007) and IV (TUM-RGBD fr1 + ETH3D-SLAM): one row per method, one column per sequence, and the
average; the protocol is named in the caption, the CSV and the JSON.

    from cuvo.report.tables import evaluate_methods, build_table, to_markdown, to_csv
    results = evaluate_methods({"CUVO": "runs/cuvo_kitti"}, ground_truth, layout=LAYOUTS["kitti"], protocol="sim3")
    table = build_table(results, LAYOUTS["kitti"], metric="ate")
    print(to_markdown(table))

A results folder holds one estimate per sequence, found as (first match) `DIR/<seq>/trajectory.txt` (what
`cuvo run` writes), `DIR/<seq>.txt`, `DIR/<seq>/<anything>.txt` for a single file, with `<seq>` the full
sequence name or the table's short column name (e.g. `rgbd_dataset_freiburg1_desk` or `desk`).
Ground truth comes from a folder of files named the same way (`--gt-dir`, e.g. KITTI's `poses/`) or from the
dataset adapters (`cuvo.data.registry`). A sequence that is missing or fails to evaluate is shown as `×`
with the reason kept in the JSON; the average is `-` unless every column of the row has a value (as in the
paper), and the CSV also gives the mean over the sequences that do.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.pairing import estimate_files


@dataclass(frozen=True)
class TableLayout:
    """Columns of one of the paper's tables: (column label, sequence names that match it)."""

    name: str
    title: str
    dataset: str
    columns: tuple[tuple[str, tuple[str, ...]], ...]
    group: str = ""

    @property
    def labels(self) -> list[str]:
        return [c[0] for c in self.columns]


def _kitti() -> TableLayout:
    return TableLayout("kitti", "KITTI odometry (Table I layout)", "kitti",
                       tuple((f"{i:02d}", (f"{i:02d}", str(i))) for i in range(11)), "KITTI")


def _tartanair() -> TableLayout:
    cols = []
    for kind in ("ME", "MH"):
        for i in range(8):
            label = f"{kind}{i:03d}"
            cols.append((label, (label, label.lower(), f"{kind} {i:03d}")))
    return TableLayout("tartanair", "TartanAir test set (Table II layout)", "tartanair_test", tuple(cols), "TartanAir")


TUM_FR1 = ("360", "desk", "desk2", "floor", "plant", "room", "rpy", "teddy", "xyz")


def _tum() -> TableLayout:
    return TableLayout("tum", "TUM-RGBD fr1 (Table IV layout)", "tum",
                       tuple((s, (f"rgbd_dataset_freiburg1_{s}", f"freiburg1_{s}", f"fr1_{s}", f"fr1/{s}", s))
                             for s in TUM_FR1), "TUM-RGBD")


ETH3D_SET1 = ("cables_1", "camera_shake_1", "ceiling_1", "desk_changing_1", "einstein_1",
              "einstein_global_light_changes_1", "kidnap_1", "large_loop_1", "mannequin_1", "mannequin_face_1",
              "motion_1", "plant_1", "plant_scene_1", "reflective_1", "sfm_lab_room_1", "sofa_1", "vicon_light_1")
"""Table IV's ETH3D-SLAM "training sequences from set 1". Open choice: the paper lists none; we read "set 1" as
the training sequences whose name ends in `_1` (the first recording of each scene), without the dark one
(`sofa_dark_1`), as DROID-SLAM's ETH3D evaluation leaves out the dark scenes."""

EUROC = ("MH_01_easy", "MH_02_easy", "MH_03_medium", "MH_04_difficult", "MH_05_difficult", "V1_01_easy",
         "V1_02_medium", "V1_03_difficult", "V2_01_easy", "V2_02_medium", "V2_03_difficult")
"""The EuRoC MAV sequences (Tables VIII and IX report one EuRoC number, the mean over the sequences evaluated)."""


def _eth3d() -> TableLayout:
    return TableLayout("eth3d", "ETH3D-SLAM training set 1 (Table IV layout)", "eth3d",
                       tuple((s, (s,)) for s in ETH3D_SET1), "ETH3D-SLAM")


def _euroc() -> TableLayout:
    return TableLayout("euroc", "EuRoC MAV (Tables VIII / IX column)", "euroc",
                       tuple((s, (s, s.rsplit("_", 1)[0], s.replace("_", "")[:4])) for s in EUROC), "EuRoC")


LAYOUTS = {"kitti": _kitti(), "tartanair": _tartanair(), "tum": _tum(), "eth3d": _eth3d(), "euroc": _euroc()}
"""Built-in layouts: `kitti` (Table I), `tartanair` (Table II), `tum` and `eth3d` (Table IV), `euroc` (the
EuRoC column of Tables VIII / IX). `custom_layout` makes one from any sequence list."""

PARTIAL_FRACTION = 0.9
"""A result whose matched poses cover less than this share of the ground truth is marked partial (†): a clip
is not the sequence the column stands for."""

METRICS = {
    "ate": ("ATE [m]", lambda r: r.ate_rmse),
    "rpe_t": ("RPE trans [m]", lambda r: r.rpe_trans_rmse),
    "rpe_r": ("RPE rot [deg]", lambda r: r.rpe_rot_rmse),
    "t_rel": ("t_rel [%]", lambda r: r.t_rel),
    "r_rel": ("r_rel [deg/100m]", lambda r: r.r_rel),
}


def custom_layout(sequences, name: str = "custom", title: str = "Sequences", dataset: str = "", group: str = "") -> TableLayout:
    """A layout whose columns are the given sequence names."""
    seqs = [str(s) for s in sequences]
    if not seqs:
        raise UserError("a table needs at least one sequence")
    return TableLayout(name, title, dataset, tuple((s, (s,)) for s in seqs), group or dataset)


@dataclass
class SequenceResult:
    """One method on one sequence."""

    method: str
    column: str
    sequence: str | None
    estimate: str | None
    protocol: str
    gt_scale: str
    ate_rmse: float | None = None
    rpe_trans_rmse: float | None = None
    rpe_rot_rmse: float | None = None
    t_rel: float | None = None
    r_rel: float | None = None
    matched: int = 0
    num_poses: int = 0
    gt_poses: int = 0
    match: str = ""
    error: str | None = None

    @property
    def partial(self) -> bool:
        """The estimate covers less than `PARTIAL_FRACTION` of the ground truth's poses."""
        return self.error is None and self.gt_poses > 0 and self.matched < PARTIAL_FRACTION * self.gt_poses


# -- finding files ---------------------------------------------------------------------------------


def find_estimate(results_dir: Path, names) -> Path | None:
    """The estimate file of a sequence in a results folder (see the module docstring), or None. Names are
    matched as `cuvo eval --est-dir` matches them (`cuvo.trajectory.pairing.estimate_files`: `cuvo run` folders,
    files with or without an `_est` suffix), then a file named exactly `name`, then a folder's single .txt file."""
    by_name = estimate_files(results_dir) if Path(results_dir).is_dir() else {}
    for name in names:
        if name in by_name:
            return by_name[name]
        if (results_dir / name).is_file():
            return results_dir / name
        folder = results_dir / name
        if folder.is_dir():
            files = [p for p in folder.glob("*.txt") if p.name not in ("times.txt", "uncertainty.txt")]
            if len(files) == 1:
                return files[0]
    return None


def _names(column: tuple[str, tuple[str, ...]]) -> tuple[str, ...]:
    label, names = column
    return tuple(dict.fromkeys((*names, label)))


def ground_truth_from_dir(gt_dir: Path, layout: TableLayout, fmt: str | None = None) -> dict:
    """{column label: ground-truth file} for the files of `gt_dir` matching the layout's sequences."""
    found = {}
    for column in layout.columns:
        path = find_estimate(gt_dir, _names(column))
        if path is None:
            for name in _names(column):
                for candidate in (gt_dir / name / "groundtruth.txt", gt_dir / name / "pose_left.txt",
                                  gt_dir / name / "gt.txt"):
                    if candidate.is_file():
                        path = candidate
                        break
                if path is not None:
                    break
        if path is not None:
            found[column[0]] = path
    return found


def ground_truth_from_dataset(dataset: str, root, layout: TableLayout) -> dict:
    """{column label: Trajectory} from the dataset adapters, for the layout's sequences that exist there."""
    from cuvo.data import registry

    adapter = registry.get_adapter(dataset)
    available = set(adapter.list_sequences(root))
    found = {}
    for label, names in layout.columns:
        for name in (*names, label):
            if name in available:
                sequence = registry.open_sequence(dataset, root, name)
                if sequence.has_ground_truth:
                    found[label] = sequence.ground_truth
                break
    return found


# -- evaluating ------------------------------------------------------------------------------------


def _load(path, fmt):
    from cuvo.trajectory.protocols import load_trajectory

    return load_trajectory(path, fmt)


def evaluate_sequence(est_path: Path, gt, *, method: str, column: str, protocol: str = "sim3",
                      gt_scale: str = "none", est_format: str | None = None, gt_format: str | None = None,
                      max_diff: float = 0.01) -> SequenceResult:
    """Evaluate one estimate file against ground truth (a path or a Trajectory) -> `SequenceResult`."""
    from cuvo.trajectory.associate import pose_pairing
    from cuvo.trajectory.protocols import evaluate_pair

    result = SequenceResult(method, column, column, str(est_path), protocol, gt_scale)
    try:
        est, _, est_implicit = _load(est_path, est_format)
        if isinstance(gt, (str, Path)):
            gt_traj, _, gt_implicit = _load(gt, gt_format)
        else:
            gt_traj, gt_implicit = gt, False  # a trajectory in memory (a dataset's) has its timestamps
        match = pose_pairing(est_implicit, gt_implicit, est.num_poses, gt_traj.num_poses)
        ev = evaluate_pair(est, gt_traj, protocol=protocol, gt_scale=gt_scale, match=match, max_diff=max_diff,
                           est_name=str(est_path), gt_name=str(gt if isinstance(gt, (str, Path)) else column))
    except (UserError, ValueError) as exc:
        result.error = str(exc)
        return result
    result.ate_rmse = float(ev.ate.rmse)
    result.rpe_trans_rmse = float(ev.rpe.trans.rmse)
    result.rpe_rot_rmse = float(ev.rpe.rot_deg.rmse)
    if ev.kitti is not None:
        result.t_rel = float(ev.kitti.t_rel_pct)
        result.r_rel = float(ev.kitti.r_rel_deg_per_100m)
    result.matched, result.num_poses, result.match = int(ev.matched), int(ev.num_poses), match
    result.gt_poses = int(gt_traj.num_poses)
    return result


def pair_estimates(results_dir: Path, layout: TableLayout) -> dict[str, Path | None]:
    """{column label: estimate file or None} of a results folder, paired by sequence name (`find_estimate`):
    the one place results are matched to sequences."""
    return {column[0]: find_estimate(Path(results_dir), _names(column)) for column in layout.columns}


def evaluate_methods(methods: dict, ground_truth: dict, layout: TableLayout, protocol: str = "sim3",
                     gt_scale: str = "none", est_format: str | None = None, gt_format: str | None = None,
                     max_diff: float = 0.01) -> list[SequenceResult]:
    """Every method (name -> results folder) on every column of `layout` that has ground truth."""
    from cuvo.trajectory.protocols import check_options

    check_options(protocol, gt_scale)
    results = []
    for method, folder in methods.items():
        folder = Path(folder)
        if not folder.is_dir():
            raise UserError(f"{folder}: results folder not found (method {method})")
        for label, est_path in pair_estimates(folder, layout).items():
            if label not in ground_truth:
                results.append(SequenceResult(method, label, None, None if est_path is None else str(est_path),
                                              protocol, gt_scale, error="no ground truth"))
                continue
            if est_path is None:
                results.append(SequenceResult(method, label, None, None, protocol, gt_scale,
                                              error=f"no estimate in {folder}"))
                continue
            results.append(evaluate_sequence(est_path, ground_truth[label], method=method, column=label,
                                             protocol=protocol, gt_scale=gt_scale, est_format=est_format,
                                             gt_format=gt_format, max_diff=max_diff))
    return results


# -- tables ------------------------------------------------------------------------------------------


@dataclass
class Table:
    """Rows = methods, columns = sequences + Avg."""

    layout: TableLayout
    metric: str
    protocol: str
    gt_scale: str
    columns: list[str]
    rows: dict = field(default_factory=dict)  # method -> {column: value or None}
    errors: dict = field(default_factory=dict)  # (method, column) -> reason
    partial: dict = field(default_factory=dict)  # (method, column) -> "51 of 1101 ground-truth poses"

    def average(self, method: str, complete_only: bool = True) -> float | None:
        values = [self.rows[method].get(c) for c in self.columns]
        present = [v for v in values if v is not None and math.isfinite(v)]
        if not present or (complete_only and len(present) != len(values)):
            return None
        return float(np.mean(present))

    @property
    def caption(self) -> str:
        from cuvo.trajectory.protocols import PROTOCOL_DESCRIPTIONS

        label = METRICS[self.metric][0]
        scale = ", each step rescaled to the ground-truth step length first" if self.gt_scale == "per-frame" else ""
        return (f"{self.layout.title}: {label}, lower is better. Protocol: {self.protocol} ({PROTOCOL_DESCRIPTIONS[self.protocol]}){scale}. "
                "× = missing or failed; Avg over all columns, '-' when a column is missing.")


def build_table(results: list[SequenceResult], layout: TableLayout, metric: str = "ate") -> Table:
    """Arrange results (from `evaluate_methods`) in the layout."""
    if metric not in METRICS:
        raise UserError(f"unknown metric {metric!r}; choose one of {', '.join(METRICS)}")
    if not results:
        raise UserError("no results to tabulate")
    getter = METRICS[metric][1]
    table = Table(layout, metric, results[0].protocol, results[0].gt_scale, layout.labels)
    for r in results:
        if r.partial:
            table.partial[(r.method, r.column)] = f"{r.matched} of {r.gt_poses} ground-truth poses"
        row = table.rows.setdefault(r.method, {c: None for c in table.columns})
        value = None if r.error else getter(r)
        row[r.column] = value if value is not None and math.isfinite(value) else None
        if r.error:
            table.errors[(r.method, r.column)] = r.error
        elif value is None:
            table.errors[(r.method, r.column)] = f"{metric} not available (e.g. KITTI metrics need >= 100 m)"
    return table


def _cell(value: float | None, digits: int) -> str:
    return "×" if value is None else f"{value:.{digits}f}"


def _digits(table: Table) -> int:
    values = [v for row in table.rows.values() for v in row.values() if v is not None]
    if not values:
        return 2
    return 3 if np.median(np.abs(values)) < 1 else 2


def to_markdown(table: Table, digits: int | None = None) -> str:
    """Markdown: caption line, then the table (methods x sequences + Avg)."""
    d = _digits(table) if digits is None else digits
    group = table.layout.group or table.layout.dataset
    head = ["Method", *table.columns, "Avg"]
    lines = [f"**{table.caption}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, row in table.rows.items():
        avg = table.average(method)
        cells = [_cell(row[c], d) + ("†" if (method, c) in table.partial else "") for c in table.columns]
        cells += ["-" if avg is None else f"{avg:.{d}f}"]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    if group:
        lines.insert(1, f"{group}")
    lines += notes(table)
    return "\n".join(lines)


def notes(table: Table) -> list[str]:
    """The lines under a table: partial results (†) and missing / failed cells with their reasons."""
    lines = []
    if table.partial:
        lines += ["", "† partial: the estimate covers only part of the sequence, so it is not the column's number:"]
        lines += [f"- {method} / {column}: {what}" for (method, column), what in table.partial.items()]
    if table.errors:
        lines += ["", "Missing / failed:"]
        for (method, column), reason in table.errors.items():
            lines.append(f"- {method} / {column}: {reason.splitlines()[0] if reason else ''}")
    return lines


def to_csv(table: Table) -> str:
    """CSV: `method, <columns...>, avg, avg_available, n, protocol, gt_scale, metric` (empty = missing)."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["method", *table.columns, "avg", "avg_available", "n", "protocol", "gt_scale", "metric"])
    for method, row in table.rows.items():
        avg, avg_any = table.average(method), table.average(method, complete_only=False)
        n = sum(1 for c in table.columns if row[c] is not None)
        writer.writerow([method, *("" if row[c] is None else f"{row[c]:.6g}" for c in table.columns),
                         "" if avg is None else f"{avg:.6g}", "" if avg_any is None else f"{avg_any:.6g}", n,
                         table.protocol, table.gt_scale, table.metric])
    return out.getvalue()


def results_to_json(results: list[SequenceResult], layout: TableLayout) -> str:
    return json.dumps({"layout": layout.name, "results": [asdict(r) for r in results]}, indent=2)


def subset_layout(layout: TableLayout, labels) -> TableLayout:
    """The layout restricted to some columns (by label or sequence name), in the given order."""
    wanted = [str(x) for x in labels]
    columns = []
    for want in wanted:
        match = [c for c in layout.columns if want == c[0] or want in c[1]]
        if not match:
            raise UserError(f"sequence {want!r} is not a column of {layout.name} ({', '.join(layout.labels)})")
        columns.append(match[0])
    return TableLayout(layout.name, layout.title, layout.dataset, tuple(columns), layout.group)
