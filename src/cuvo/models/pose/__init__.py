"""CUVO's pose network (docs/design.md §3.2): TartanVO's encoder and global heads, context attention, U-Net local pose
with uncertainty selection, fusion; the network encoding and the pose-network inputs.

    from cuvo.models.pose import PoseNet, PoseNetConfig, intrinsics_layer, flow_input
    net = PoseNet(PoseNetConfig.for_variant("full"))            # width_multiplier=0.5 for a small one
    out = net(flow_input(flow), intrinsics_layer(K, (448, 640)), context=C, uncertainty=U_quarter)
"""

from cuvo.models.pose.attention import ChannelAttention, ContextAttention, PixelAttention
from cuvo.models.pose.config import VARIANTS, PoseNetConfig, scaled_widths
from cuvo.models.pose.decoder import UNetDecoder
from cuvo.models.pose.encoder import STAGES, TartanVOEncoder
from cuvo.models.pose.fusion import fuse_poses
from cuvo.models.pose.heads import PoseHead
from cuvo.models.pose.inputs import (
    flow_input,
    intrinsics_layer,
    pose_downscale,
    transformed_intrinsics_layer,
    uncertainty_input,
)
from cuvo.models.pose.posenet import PoseNet, PoseNetOutput
from cuvo.models.pose.selection import Selection, select_by_uncertainty
from cuvo.models.pose.tartanvo import TartanVOPoseNet
from cuvo.models.pose.uncertainty import UncertaintyMaps

__all__ = [
    "ChannelAttention", "ContextAttention", "PixelAttention", "PoseHead", "PoseNet", "PoseNetConfig",
    "PoseNetOutput", "STAGES", "Selection", "TartanVOEncoder", "TartanVOPoseNet", "UNetDecoder", "UncertaintyMaps",
    "VARIANTS", "flow_input", "fuse_poses", "intrinsics_layer", "pose_downscale", "scaled_widths",
    "select_by_uncertainty", "transformed_intrinsics_layer", "uncertainty_input",
]
