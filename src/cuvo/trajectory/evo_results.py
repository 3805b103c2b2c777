"""`cuvo eval --save-results`: the ATE of one evaluation as a result zip that evo's `evo_res` reads.

The layout is the one evo 1.38 writes with `evo_ape --save_results` (and reads with `load_res_file`):

| member | content |
|---|---|
| `info.json` | `title` (evo's APE title: "APE w.r.t. translation part (m)" + the alignment line), `ref_name`, `est_name`, `label` "APE (m)" |
| `stats.json` | `rmse, mean, median, std, min, max, sse` of the ATE (m) |
| `error_array.npy` | (N,) ATE per matched pose (m) |
| `timestamps.npy`, `seconds_from_start.npy` | (N,) the matched estimate's timestamps; only for files with time |
| `distances_from_start.npy`, `distances.npy` | (N,) path length along the matched ground truth / aligned estimate; only for files with time |
| `alignment_transformation_sim3.npy` | 4x4 `[[s R, t], [0, 1]]`, when the protocol aligns |
| `<name>.tum` (`.kitti` without time) | the matched ground truth and the aligned estimate |

This module only writes; it never imports evo.
"""

from __future__ import annotations

import io as _stdio
import json
import zipfile
from pathlib import Path

import numpy as np

from cuvo.errors import UserError
from cuvo.trajectory.io import kitti_lines, tum_lines

#: evo's second title line for the protocols evo has; the others name the cuvo protocol
_EVO_ALIGNMENT_TITLE = {
    "none": "(not aligned)",
    "origin": "(with origin alignment)",
    "se3": "(with SE(3) Umeyama alignment)",
    "sim3": "(with Sim(3) Umeyama alignment)",
}


def results_title(result) -> str:
    """evo's APE title for `result` (an `EvalResult`), e.g. "APE w.r.t. translation part (m)\\n(with Sim(3)
    Umeyama alignment) (aligned poses: 50)"."""
    line = _EVO_ALIGNMENT_TITLE.get(result.protocol, f"(cuvo protocol {result.protocol})")
    if result.alignment.num_aligned is not None:
        line += f" (aligned poses: {result.alignment.num_aligned})"
    return "APE w.r.t. translation part (m)\n" + line


def _npy(array) -> bytes:
    buf = _stdio.BytesIO()
    np.save(buf, np.asarray(array, dtype=np.float64))
    return buf.getvalue()


def _member_names(est_name: str, gt_name: str) -> tuple[str, str]:
    ref, est = Path(gt_name).stem or "reference", Path(est_name).stem or "estimate"
    if ref == est:
        ref, est = f"{ref}_gt", f"{est}_est"
    return ref, est


def write_evo_results(path, result, *, est_name: str, gt_name: str, timed: bool = True) -> Path:
    """Write `result`'s ATE as an evo result zip at `path` (see the module docstring).

    `timed`: the files carry time (False for KITTI/TartanAir files matched pose by pose: no time arrays,
    trajectories as `.kitti`, as evo does for paths). Returns the path written.
    """
    errors = np.asarray(result.ate_errors, dtype=np.float64)
    stats = dict(result.ate.to_dict())
    stats["sse"] = float(np.sum(errors * errors))
    info = {"title": results_title(result), "ref_name": str(gt_name), "est_name": str(est_name), "label": "APE (m)"}
    est, gt = result.est_aligned, result.gt_matched
    ref_member, est_member = _member_names(est_name, gt_name)
    out = Path(path)
    try:
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("info.json", json.dumps(info))
            archive.writestr("stats.json", json.dumps({k: float(v) for k, v in stats.items()}))
            archive.writestr("error_array.npy", _npy(errors))
            if timed:
                archive.writestr("timestamps.npy", _npy(est.timestamps))
                archive.writestr("seconds_from_start.npy", _npy(est.timestamps - est.timestamps[0]))
                archive.writestr("distances_from_start.npy", _npy(gt.distances))
                archive.writestr("distances.npy", _npy(est.distances))
            if result.alignment.method != "none":
                archive.writestr("alignment_transformation_sim3.npy", _npy(result.alignment.matrix))
            suffix, lines = (".tum", tum_lines) if timed else (".kitti", kitti_lines)
            archive.writestr(ref_member + suffix, "\n".join(lines(gt)) + "\n")
            archive.writestr(est_member + suffix, "\n".join(lines(est)) + "\n")
    except OSError as exc:
        raise UserError(f"{out}: cannot write results: {exc.strerror or exc}") from None
    return out
