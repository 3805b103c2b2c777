"""The `cuvo eval --plot` figure: the aligned estimate over the ground truth (top view) and the ATE over time."""

from __future__ import annotations

from pathlib import Path


from cuvo.errors import UserError
from cuvo.report.figures import top_view_axes



def plot_evaluation(result, path, *, title: str | None = None, dpi: int = 120) -> Path:
    """Write a PNG with two panels: top view of ground truth and aligned estimate, and ATE per pose vs time.

    `result` is a `cuvo.trajectory.protocols.EvalResult`.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    gt = result.gt_matched
    est = result.est_aligned
    a, b = top_view_axes(gt)  # drops the cameras' down axis (KITTI: y)
    names = "xyz"
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5))
    ax0.plot(gt.positions[:, a], gt.positions[:, b], "-", color="0.3", lw=1.5, label="ground truth")
    ax0.plot(est.positions[:, a], est.positions[:, b], "-", color="tab:red", lw=1.0, label="estimate (aligned)")
    ax0.plot(gt.positions[0, a], gt.positions[0, b], "o", color="0.3", ms=5)
    ax0.set_xlabel(f"{names[a]} [m]")
    ax0.set_ylabel(f"{names[b]} [m]")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.grid(True, alpha=0.3)
    ax0.legend(loc="best")
    ax0.set_title("top view")
    t = gt.timestamps - gt.timestamps[0]
    ax1.plot(t, result.ate_errors, "-", color="tab:blue", lw=1.0)
    ax1.axhline(result.ate.rmse, color="tab:blue", ls="--", lw=0.8, label=f"rmse {result.ate.rmse:.4f} m")
    ax1.set_xlabel("time [s] (frame index for files without time)")
    ax1.set_ylabel("ATE [m]")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="best")
    ax1.set_title("absolute position error")
    head = title or f"protocol {result.protocol}, gt-scale {result.gt_scale}: ATE rmse {result.ate.rmse:.4f} m"
    if result.kitti is not None:
        head += f", t_rel {result.kitti.t_rel_pct:.2f} %, r_rel {result.kitti.r_rel_deg_per_100m:.2f} deg/100m"
    fig.suptitle(head)
    fig.tight_layout()
    out = Path(path)
    try:
        fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise UserError(f"{out}: cannot write plot: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return out
