"""A live web viewer of a VO run (optional extra `cuvo[viz]`, built on viser; see docs/viewer.md).

    from cuvo.viz import LiveViewer

    viewer = LiveViewer(port=8080, record="run.html")   # serves http://127.0.0.1:8080
    viewer.set_camera(intrinsics, image_size)
    viewer.set_ground_truth(gt_positions)               # optional, (M,3)
    viewer.add_frame(index, T_w_c, image=..., flow=..., uncertainty=..., gt_position=...)
    viewer.close()                                      # writes the recording

`cuvo run --viz` feeds it through `cuvo.viz.feed.RunFeed`. Nothing outside this package imports it unless the
viewer is asked for, so the core install does not need viser.
"""

from __future__ import annotations

__all__ = ["LiveViewer", "RunFeed"]


def __getattr__(name: str):
    # lazy: `import cuvo.viz.scene` (pure numpy) must not start importing viser
    if name == "LiveViewer":
        from cuvo.viz.viewer import LiveViewer

        return LiveViewer
    if name == "RunFeed":
        from cuvo.viz.feed import RunFeed

        return RunFeed
    raise AttributeError(name)
