"""Pairing estimate files with ground-truth files by sequence name (`cuvo eval --est-dir/--gt-dir`, reports).

A file's sequence name is its stem with one role suffix removed, case-insensitively: `_gt`, `-gt`,
`_groundtruth`, `-groundtruth`, `_ground_truth` for ground truth; `_est`, `-est`, `_estimate`, `-estimate`
for estimates. So `09.txt` pairs with `09.txt`, `MH_01_est.txt` with `MH_01_gt.csv`, and
`pose_est.txt` with `pose_gt.txt`. Candidate files are the regular, non-hidden files of the folder with a
suffix in `TRAJECTORY_SUFFIXES` whose stem does not end in `times` (KITTI `times.txt` files). An estimate folder
may also hold the output folders of `cuvo run` (`<sequence>/trajectory.txt`): each is named after its folder.

    from cuvo.trajectory.pairing import pair_directories
    for pair in pair_directories("results/", "poses/").pairs:  # sorted by name, "2" before "10"
        pair.name, pair.est_path, pair.gt_path

Every estimate must have a ground truth (else `UserError` naming the estimates without one); ground truth
without an estimate is allowed and listed in `Pairing.unmatched_gt`. Two files of one folder with the same
sequence name are refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from cuvo.errors import UserError

TRAJECTORY_SUFFIXES = (".txt", ".csv", ".tum", ".kitti")
ROLE_SUFFIXES = {
    "gt": ("_ground_truth", "_groundtruth", "-groundtruth", "_gt", "-gt"),
    "est": ("_estimate", "-estimate", "_est", "-est"),
}


@dataclass(frozen=True)
class SequencePair:
    """One sequence: its name, the estimate file and the ground-truth file."""

    name: str
    est_path: Path
    gt_path: Path


@dataclass(frozen=True)
class Pairing:
    """The pairs (sorted by name) and the ground-truth names that no estimate uses."""

    pairs: tuple[SequencePair, ...]
    unmatched_gt: tuple[str, ...]


def sequence_name(path, role: str) -> str:
    """The sequence name of a file: its stem without one `role` suffix (`role`: "gt" or "est")."""
    if role not in ROLE_SUFFIXES:
        raise ValueError(f"role must be 'gt' or 'est', got {role!r}")
    stem = Path(path).stem
    low = stem.lower()
    for suffix in ROLE_SUFFIXES[role]:
        if low.endswith(suffix) and len(stem) > len(suffix):
            return stem[: -len(suffix)]
    return stem


def natural_key(name: str) -> list:
    """Sort key that orders digit runs by value ("2" before "10")."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def trajectory_files(folder) -> list[Path]:
    """The candidate trajectory files of `folder` (see the module docstring)."""
    root = Path(folder)
    if not root.is_dir():
        raise UserError(f"{root}: not a folder")
    return sorted(
        p
        for p in root.iterdir()
        if p.is_file()
        and not p.name.startswith(".")
        and p.suffix.lower() in TRAJECTORY_SUFFIXES
        and not p.stem.lower().endswith("times")
    )


RUN_TRAJECTORY = "trajectory.txt"
"""The trajectory file of a `cuvo run` output folder."""


def run_folders(folder) -> list[Path]:
    """The `<sequence>/trajectory.txt` files of the `cuvo run` output folders directly under `folder`."""
    root = Path(folder)
    if not root.is_dir():
        raise UserError(f"{root}: not a folder")
    return sorted(p / RUN_TRAJECTORY for p in root.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and (p / RUN_TRAJECTORY).is_file())


def estimate_files(folder) -> dict[str, Path]:
    """{sequence name: estimate file} of an estimate folder: its trajectory files (a role suffix removed) and
    its `cuvo run` output folders. Two entries with one name are refused."""
    return _by_name(trajectory_files(folder) + run_folders(folder), "est", folder)


def _name(path: Path, role: str) -> str:
    if role == "est" and path.name == RUN_TRAJECTORY and path.parent.name:
        return path.parent.name  # a run folder: named after the folder
    return sequence_name(path, role)


def _by_name(files: list[Path], role: str, folder) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for path in files:
        name = _name(path, role)
        if name in out:
            raise UserError(f"{folder}: {out[name].name} and {path.name} are both sequence {name!r}")
        out[name] = path
    return out


def pair_files(est_files, gt_files, *, est_folder="estimates", gt_folder="ground truth") -> Pairing:
    """Pair two lists of files by sequence name (the folders only name the lists in messages)."""
    est = _by_name([Path(p) for p in est_files], "est", est_folder)
    gt = _by_name([Path(p) for p in gt_files], "gt", gt_folder)
    if not est:
        raise UserError(f"{est_folder}: no trajectory files ({', '.join(TRAJECTORY_SUFFIXES)})")
    missing = sorted(set(est) - set(gt), key=natural_key)
    if missing:
        shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        have = ", ".join(sorted(gt, key=natural_key)[:5]) or "none"
        raise UserError(f"{gt_folder}: no ground truth for sequence(s) {shown} of {est_folder} (found: {have})")
    names = sorted(est, key=natural_key)
    pairs = tuple(SequencePair(n, est[n], gt[n]) for n in names)
    unmatched = tuple(sorted(set(gt) - set(est), key=natural_key))
    return Pairing(pairs, unmatched)


def pair_directories(est_dir, gt_dir) -> Pairing:
    """Pair the estimates of `est_dir` (trajectory files and `cuvo run` output folders) with the trajectory files of
    `gt_dir` by sequence name."""
    return pair_files(trajectory_files(est_dir) + run_folders(est_dir), trajectory_files(gt_dir), est_folder=est_dir,
                      gt_folder=gt_dir)
