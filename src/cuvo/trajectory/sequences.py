"""Evaluating many sequences in one call (`cuvo eval --est-dir/--gt-dir`): one `EvalResult` per sequence
pair (`cuvo.trajectory.pairing`), a text table with a mean row, and the JSON record.

The mean row is the plain mean over sequences of each column (rmse of ATE, rotation ATE, RPE translation and
rotation; KITTI t_rel / r_rel only when every sequence has them, else null), as papers average per-sequence
figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.align import DegenerateAlignmentError
from cuvo.trajectory.pairing import SequencePair
from cuvo.trajectory.protocols import EvalResult, json_safe, evaluate_files

#: the table columns: (header, getter of the figure from an EvalResult, format)
COLUMNS = (
    ("ATE rmse [m]", lambda r: r.ate.rmse),
    ("ATE rot [deg]", lambda r: r.ate_rot.rmse),
    ("RPE trans [m]", lambda r: r.rpe.trans.rmse),
    ("RPE rot [deg]", lambda r: r.rpe.rot_deg.rmse),
    ("t_rel [%]", lambda r: r.kitti.t_rel_pct if r.kitti is not None else float("nan")),
    ("r_rel [deg/100m]", lambda r: r.kitti.r_rel_deg_per_100m if r.kitti is not None else float("nan")),
)
#: the JSON keys of the mean record, in the order of COLUMNS
MEAN_KEYS = ("ate_rmse", "ate_rot_deg_rmse", "rpe_trans_rmse", "rpe_rot_deg_rmse", "t_rel_pct", "r_rel_deg_per_100m")


@dataclass(frozen=True)
class SequenceResults:
    """Per-sequence results in pairing order, and the ground-truth names without an estimate."""

    names: tuple[str, ...]
    results: tuple[EvalResult, ...]
    unmatched_gt: tuple[str, ...] = ()

    def means(self) -> dict:
        """The mean over sequences of each column (NaN where a sequence lacks it)."""
        return {key: float(np.mean([get(r) for r in self.results])) for key, (_, get) in zip(MEAN_KEYS, COLUMNS)}

    def to_dict(self) -> dict:
        """`{"sequences": {name: EvalResult.to_dict()}, "mean": {...}, "num_sequences": N}`."""
        return json_safe({
            "sequences": {n: r.to_dict() for n, r in zip(self.names, self.results)},
            "mean": self.means(),
            "num_sequences": len(self.names),
        })


def evaluate_sequences(pairs: tuple[SequencePair, ...], *, fmt=None, est_fmt=None, progress=None,
                       unmatched_gt: tuple[str, ...] = (), **options) -> SequenceResults:
    """Evaluate every pair with `evaluate_files` (same options for all). A bad sequence raises a `UserError`
    that starts with its name. `progress(i, n, name)` is called before each one; `unmatched_gt` (the
    pairing's ground truth without an estimate) is carried into the result."""
    results = []
    for i, pair in enumerate(pairs):
        if progress is not None:
            progress(i, len(pairs), pair.name)
        try:
            results.append(evaluate_files(pair.est_path, pair.gt_path, fmt=fmt, est_fmt=est_fmt, **options))
        except DegenerateAlignmentError as exc:  # keeps its type: the CLI adds its flag to the message
            raise DegenerateAlignmentError(f"sequence {pair.name}: {exc}") from None
        except UserError as exc:
            raise UserError(f"sequence {pair.name}: {exc}") from None
    return SequenceResults(tuple(p.name for p in pairs), tuple(results), tuple(unmatched_gt))


def format_sequences_table(seq: SequenceResults) -> str:
    """One row per sequence (name, matched poses, the COLUMNS) and a mean row."""
    width = max([len("sequence"), len("mean")] + [len(n) for n in seq.names]) + 2
    head = f"{'sequence':<{width}}{'matched':>9}" + "".join(f"{h:>18}" for h, _ in COLUMNS)
    lines = [head]
    for name, r in zip(seq.names, seq.results):
        lines.append(f"{name:<{width}}{r.matched:>9}" + "".join(f"{get(r):>18.6f}" for _, get in COLUMNS))
    means = seq.means()
    total = sum(r.matched for r in seq.results)
    lines.append(f"{'mean':<{width}}{total:>9}" + "".join(f"{means[k]:>18.6f}" for k in MEAN_KEYS))
    return "\n".join(lines)
