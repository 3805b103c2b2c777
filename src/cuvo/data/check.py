"""`cuvo data check`: what a dataset tree holds, and what is missing from the layout the adapter expects.

`check_dataset(name, root, deep=False, **options)` opens every sequence with the dataset's adapter and
returns a `CheckReport`: per sequence the frame count, how many frames have ground truth, the intrinsics
and whether images are undistorted; `problems` for anything that stops a sequence from loading (missing or
malformed files, frame/pose count mismatches, corrupt images) and `notes` for things worth knowing that do
not (a sequence without ground truth, a TartanAir trajectory without flow). The frames are checked for
existence; the first and last are decoded (`deep=True` decodes all of them).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from cuvo.data.registry import get_adapter
from cuvo.data.sequence import FrameSizeError
from cuvo.errors import UserError


@dataclass
class CheckReport:
    dataset: str
    root: str
    layout: str
    sequences: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems and bool(self.sequences)

    def to_json(self) -> str:
        return json.dumps({**asdict(self), "ok": self.ok}, indent=2)

    def format(self) -> str:
        lines = [f"dataset {self.dataset} at {self.root}"]
        if self.sequences:
            width = max(8, *(len(s["sequence"]) for s in self.sequences))
            lines.append(f"  {'sequence':<{width}}  {'frames':>7}  {'with gt':>7}  intrinsics fx fy cx cy")
            for s in self.sequences:
                k = " ".join(f"{v:.3f}" for v in s["intrinsics"])
                extra = "  (undistorted)" if s.get("undistorted") else ""
                extra += f"  skipped {s['skipped']}" if s.get("skipped") else ""
                lines.append(f"  {s['sequence']:<{width}}  {s['frames']:>7}  {s['ground_truth']:>7}  {k}{extra}")
            frames = sum(s["frames"] for s in self.sequences)
            gt = sum(s["ground_truth"] for s in self.sequences)
            lines.append(f"  found {len(self.sequences)} sequence(s), {frames} frames, {gt} with ground truth")
        for note in self.notes:
            lines.append(f"  note: {note}")
        if self.problems:
            lines.append(f"BROKEN: {len(self.problems)} problem(s)")
            lines += [f"  - {p}" for p in self.problems]
            lines.append("expected layout:")
            lines += [f"  {ln}" for ln in self.layout.splitlines()]
        else:
            lines.append("OK" if self.sequences else "BROKEN: no sequences")
        return "\n".join(lines)


def _check_frames(seq, deep: bool, problems: list[str]) -> None:
    indices = range(len(seq)) if deep else sorted({0, len(seq) - 1})
    bad = []
    for i in indices:
        try:
            image = seq.image(i)
        except FrameSizeError as exc:
            problems.append(f"{seq.name}: {exc}")
            return
        except UserError as exc:
            bad.append(str(exc))
            continue
        if seq.camera.size is not None and image.shape[:2] != seq.camera.size:
            h, w = seq.camera.size
            problems.append(f"{seq.name}: {seq.source.describe(i)} is {image.shape[1]}x{image.shape[0]} but the "
                            f"camera is {w}x{h}")
            return
    if bad:
        problems.append(f"{seq.name}: {len(bad)} frame(s) do not decode; first: {bad[0]}")


def _tartanair_extras(root: Path, seq_name: str, problems: list[str], notes: list[str]) -> None:
    from cuvo.data.tartanair import load_trajectory

    folder = root / seq_name if seq_name != root.name else root
    if not (folder / "image_left").is_dir():
        return
    traj = load_trajectory(folder)
    n = len(traj.images)
    for what, sub, names in (("depth", "depth_left", [traj.depth_path(i).name for i in range(n)]),
                             ("flow", "flow", [f"{i:06d}_{i + 1:06d}_{kind}.npy" for i in range(n - 1) for kind in ("flow", "mask")])):
        directory = folder / sub
        if not directory.is_dir():
            notes.append(f"{seq_name}: no {sub}/ folder ({what} not available)")
            continue
        present = set(os.listdir(directory))
        missing = [name for name in names if name not in present]
        if missing:
            problems.append(f"{seq_name}: {len(missing)} of {len(names)} {what} files missing in {directory} "
                            f"(first: {missing[0]})")


def check_dataset(name: str, root: str | os.PathLike, deep: bool = False, **options) -> CheckReport:
    """Open every sequence of dataset `name` under `root` and report (see the module docstring)."""
    adapter = get_adapter(name)
    root = Path(root)
    report = CheckReport(adapter.NAME, str(root), adapter.LAYOUT)
    if not root.exists():
        report.problems.append(f"{root}: not found")
        return report
    try:
        names = adapter.list_sequences(root)
    except UserError as exc:
        report.problems.append(str(exc).split("\n")[0])
        return report
    if not names:
        report.problems.append(f"{root}: no {adapter.NAME} sequences found")
        return report
    for seq_name in names:
        label = root.resolve().name if seq_name == "." else seq_name
        try:
            seq = adapter.open_sequence(root, seq_name, **options)
        except UserError as exc:
            report.problems.append(f"{label}: {exc}")
            continue
        summary = seq.summary()
        report.sequences.append(summary)
        _check_frames(seq, deep, report.problems)
        if seq.poses is None:
            report.notes.append(f"{seq.name}: no ground truth")
        elif summary["ground_truth"] == 0:
            report.problems.append(f"{seq.name}: the ground truth ({seq.ground_truth_path}) covers none of the "
                                   f"{len(seq)} frame timestamps")
        elif summary["ground_truth"] < len(seq):
            report.notes.append(f"{seq.name}: {len(seq) - summary['ground_truth']} of {len(seq)} frames fall "
                                "outside the ground truth (no pose)")
        if adapter.NAME == "tartanair":
            try:
                _tartanair_extras(root, seq_name, report.problems, report.notes)
            except UserError as exc:
                report.problems.append(f"{label}: {exc}")
    return report
