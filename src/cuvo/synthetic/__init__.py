"""Synthetic TartanAir-format worlds with exact ground truth, and the stage-1 flow-only sampler.

A CPU renderer (vectorised ray casting of textured rectangles and boxes) of rooms, corridors, street
canyons and open ground with obstacles, textured with real photographs mixed with procedural noise, seen
along camera paths in four motion styles, with independently moving boxes; exact depth, flow, occlusion
masks and poses. See docs/synthetic.md.

    from cuvo.synthetic import SynthConfig, render_sequence, generate_sequence, FlowSampler
    seq = render_sequence(SynthConfig(frames=20, seed=1, style="driving", moving_objects=2))
    generate_sequence("out/P000", SynthConfig(frames=100, seed=1))      # TartanAir layout
    sampler = FlowSampler(size=(448, 640), length=100_000, seed=0, motion="tartanair")
"""

from cuvo.synthetic.flow_sampler import MOTIONS, FlowSampler, sample_intrinsics, sample_motion
from cuvo.synthetic.moving_objects import MovingObject
from cuvo.synthetic.render import (
    MASK_CROSS_OCCLUSION,
    MASK_MOVING,
    MASK_OUT_OF_VIEW,
    MASK_SELF_OCCLUSION,
    MASK_VALID,
    SKY_DEPTH,
    View,
    decode_mask,
    exact_flow,
    render_view,
)
from cuvo.synthetic.scene import SCENE_PRESETS, Scene, build_scene
from cuvo.synthetic.trajectories import MOTION_STYLES, CameraPath, make_trajectory
from cuvo.synthetic.world import (
    SynthConfig,
    SyntheticSequence,
    World,
    build_world,
    iter_frames,
    render_pair,
    render_sequence,
    render_views,
)
from cuvo.synthetic.writer import LAYOUTS, generate_sequence

__all__ = [
    "CameraPath", "FlowSampler", "LAYOUTS", "MASK_CROSS_OCCLUSION", "MASK_MOVING", "MASK_OUT_OF_VIEW",
    "MASK_SELF_OCCLUSION", "MASK_VALID", "MOTIONS", "MOTION_STYLES", "MovingObject", "SCENE_PRESETS", "SKY_DEPTH",
    "Scene", "SynthConfig", "SyntheticSequence", "View", "World", "build_scene", "build_world", "decode_mask",
    "generate_sequence", "iter_frames", "make_contact_sheet", "make_trajectory", "exact_flow", "render_pair",
    "render_sequence", "render_view", "render_views", "sample_intrinsics", "sample_motion",
]


def __getattr__(name: str):
    # lazy, so that `python -m cuvo.synthetic.contact_sheet` does not import its own module twice
    if name == "make_contact_sheet":
        from cuvo.synthetic.contact_sheet import make_contact_sheet

        return make_contact_sheet
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
