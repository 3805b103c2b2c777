"""SEA-RAFT optical flow (S and M), numerically the official implementation, plus MoL uncertainty,
fine-tuning loss, metrics and the frame-by-frame pair API (`pairs`).

    from cuvo.models.flow import SEARAFT, mol_uncertainty
    model = SEARAFT("S").eval()               # or cuvo.weights.load_searaft(path, variant="S")
    out = model(image1, image2)               # (B,3,H,W) RGB in [0,255]
    out.flow, out.flows, out.infos, out.hidden, out.context
    U = mol_uncertainty(out.infos[-1])        # (B,1,H,W), CUVO Eq. 1
"""

from cuvo.models.flow.config import SEARAFT_M, SEARAFT_S, SEARAFTConfig, config_from_official_args, searaft_config
from cuvo.models.flow.corr import CorrelationPyramid
from cuvo.models.flow.finetune import train_step
from cuvo.models.flow.loss import mol_nll, sequence_mol_loss
from cuvo.models.flow.metrics import endpoint_error, flow_metrics, kitti_fl_all
from cuvo.models.flow.padder import InputPadder
from cuvo.models.flow.pairs import FrameFeatures, encode_frame, pair_flow
from cuvo.models.flow.searaft import SEARAFT, FlowOutput, build_searaft
from cuvo.models.flow.uncertainty import mol_uncertainty

__all__ = [
    "SEARAFT",
    "SEARAFTConfig",
    "SEARAFT_S",
    "SEARAFT_M",
    "FlowOutput",
    "InputPadder",
    "CorrelationPyramid",
    "FrameFeatures",
    "build_searaft",
    "config_from_official_args",
    "encode_frame",
    "endpoint_error",
    "flow_metrics",
    "kitti_fl_all",
    "mol_nll",
    "mol_uncertainty",
    "pair_flow",
    "searaft_config",
    "sequence_mol_loss",
    "train_step",
]
