"""Trajectories: the `Trajectory` type, file formats, timestamp association, alignment and metrics.

    from cuvo.trajectory import Trajectory, read_trajectory, evaluate_pair
    est = read_trajectory("est.txt", "tum"); gt = read_trajectory("gt.txt", "tum")
    result = evaluate_pair(est, gt, protocol="sim3")      # ATE / RPE / KITTI under a named protocol
    result.to_dict()                                       # the `cuvo eval --json` record

See `docs/evaluation.md` for the conventions and which settings reproduce evo, kitti-odom-eval and
TartanVO.
"""

from cuvo.trajectory.align import (
    Alignment,
    AlignmentError,
    DegenerateAlignmentError,
    align_horn_tartanvo,
    align_origin,
    align_se3,
    align_sim3,
    rescale_per_frame,
    tartanvo_scale,
    umeyama,
)
from cuvo.trajectory.associate import (
    Association,
    AssociationError,
    associate,
    evo_matches,
    match_by_index,
    matched_pair,
)
from cuvo.trajectory.io import (
    FORMATS,
    read_euroc_groundtruth,
    read_eth3d,
    read_kitti,
    read_tartanair,
    read_trajectory,
    read_tum,
    write_kitti,
    write_tartanair,
    write_trajectory,
    write_tum,
)
from cuvo.trajectory.metrics import (
    KITTI_LENGTHS,
    ErrorStats,
    KittiResult,
    RpeResult,
    ate,
    kitti_metrics,
    rpe,
    rpe_tartanvo,
)
from cuvo.trajectory.protocols import GT_SCALES, PROTOCOLS, EvalResult, evaluate_matched, evaluate_pair
from cuvo.trajectory.trajectory import Trajectory

__all__ = [
    "Alignment",
    "AlignmentError",
    "Association",
    "AssociationError",
    "DegenerateAlignmentError",
    "ErrorStats",
    "EvalResult",
    "FORMATS",
    "GT_SCALES",
    "KITTI_LENGTHS",
    "KittiResult",
    "PROTOCOLS",
    "RpeResult",
    "Trajectory",
    "align_horn_tartanvo",
    "align_origin",
    "align_se3",
    "align_sim3",
    "associate",
    "ate",
    "evaluate_matched",
    "evaluate_pair",
    "evo_matches",
    "kitti_metrics",
    "match_by_index",
    "matched_pair",
    "read_euroc_groundtruth",
    "read_eth3d",
    "read_kitti",
    "read_tartanair",
    "read_trajectory",
    "read_tum",
    "rescale_per_frame",
    "rpe",
    "rpe_tartanvo",
    "tartanvo_scale",
    "umeyama",
    "write_kitti",
    "write_tartanair",
    "write_trajectory",
    "write_tum",
]
