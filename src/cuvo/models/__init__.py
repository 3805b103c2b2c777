"""Networks: SEA-RAFT flow (`cuvo.models.flow`), the CUVO pose network (`cuvo.models.pose`) and the full model.

    from cuvo.models import CUVO, CUVOConfig, PoseNet, PoseNetConfig, TartanVOPoseNet
"""

from cuvo.models.cuvo import CUVO, CUVOConfig, CUVOOutput
from cuvo.models.pose import VARIANTS, PoseNet, PoseNetConfig, PoseNetOutput, TartanVOPoseNet

__all__ = ["CUVO", "CUVOConfig", "CUVOOutput", "PoseNet", "PoseNetConfig", "PoseNetOutput", "TartanVOPoseNet",
           "VARIANTS"]
