"""cuvo: learned monocular visual odometry (CUVO) — SEA-RAFT flow, a TartanVO-style pose network with
context attention and uncertainty-selected local pose, analogy augmentation, and evaluation that agrees
with evo, the KITTI devkit and TartanVO's evaluator.

Conventions (docs/design.md §2): OpenCV camera frame (x right, y down, z forward); `T_a_b` maps points from frame b
into frame a; trajectories hold `T_w_c` (camera-to-world) in float64; flow is (B,2,H,W) with u first.

    import cuvo
    vo = cuvo.VO("cuvo_synthetic")
    result = vo.run("frames/", intrinsics=(fx, fy, cx, cy))      # see cuvo.api
"""

__version__ = "0.1.0"

__all__ = ["VO", "VOResult", "Trajectory", "load_cuvo", "save_pretrained", "export_poses", "__version__"]

_EXPORTS = {
    "VO": "cuvo.api",
    "VOResult": "cuvo.api",
    "Trajectory": "cuvo.trajectory",
    "load_cuvo": "cuvo.weights.checkpoint",
    "save_pretrained": "cuvo.weights.pretrained",
    "export_poses": "cuvo.vo.export_formats",
}


def __getattr__(name: str):
    # imported on first use, so `import cuvo` (and the CLI's start) does not load torch
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cuvo' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
