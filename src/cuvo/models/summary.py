"""Parameter counts and FLOPs of the CUVO variants (the paper's Tables V–VI), without running real compute.

    from cuvo.models.summary import model_summary
    model_summary("full")["pose_params"]     # 19,923,545
    model_summary("full", image_size=(224, 320), width_multiplier=0.5)   # the small bundled-size model

FLOPs come from `torch.utils.flop_counter.FlopCounterMode` on the `meta` device (shapes only, no weights or
arithmetic), batch 1, and count a multiply-add as 2 FLOPs. Only convolutions and matrix products are counted
(elementwise ops, pooling, interpolation and grid sampling are not). The paper's "FLOPs" are multiply-accumulates
(MACs): TartanVO's pose network alone is 0.94 GMAC = 1.87 GFLOP at 112x160, already above the paper's 1.59 G for
the whole CUVO pose network, so compare the paper's numbers with `*_macs`.
"""

from __future__ import annotations

import functools

import torch
from cuvo.models.flop_count import flop_counter

from cuvo.errors import UserError
from cuvo.models.pose.config import VARIANTS, PoseNetConfig
from cuvo.models.pose.inputs import DOWNSCALE, NETWORK_SIZE, pose_downscale

PAPER = {"pose_params": 19.92e6, "flow_params": 8.80e6, "total_params": 28.72e6, "pose_flops": 1.59e9,
         "flow_flops": 144.42e9, "total_flops": 146.01e9}
"""Table V of the paper (CUVO, full variant; its "FLOPs" are MACs)."""


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def _flops(fn) -> int:
    counter = flop_counter(display=False)
    with counter, torch.no_grad():
        fn()
    return int(counter.get_total_flops())


def pose_parts(net) -> dict[str, int]:
    """Parameters of each block of a `PoseNet`: encoder, global heads, context attention, decoder, U convs."""
    encoder = sum(_count(getattr(net, s)) for s in ("firstconv", "layer1", "layer2", "layer3", "layer4", "layer5"))
    return {
        "encoder": encoder,
        "global_heads": _count(net.voflow_trans) + _count(net.voflow_rot),
        "context_attention": _count(net.context_attention) if net.context_attention is not None else 0,
        "decoder": _count(net.decoder) if net.decoder is not None else 0,
        "uncertainty_convs": _count(net.uncertainty_maps) if net.uncertainty_maps is not None else 0,
    }


@functools.lru_cache(maxsize=8)
def _flow_summary(flow_variant: str, image_size: tuple[int, int], flow_iters: int) -> dict:
    from cuvo.models.flow import SEARAFT

    with torch.device("meta"):
        flow_net = SEARAFT(flow_variant).eval()
        image = torch.zeros(1, 3, *image_size)
    # as CUVO runs SEA-RAFT: only the last iteration is upsampled (the official all-iterations forward is 16 G
    # more at 448x640, the upsampling head of the other iterations)
    flow_flops = _flops(lambda: flow_net(image, image, iters=flow_iters, intermediate=False))
    # one feature-encoder pass: what sequence mode saves per pair by reusing the previous frame's features
    encoder_flops = _flops(lambda: flow_net.encode_features(flow_net.prepare_image(image, flow_net.padder_for(image_size))))
    return {"flow_variant": flow_variant, "flow_input": tuple(image_size), "flow_iters": flow_iters,
            "flow_params": _count(flow_net), "flow_flops": flow_flops, "flow_macs": flow_flops // 2,
            "flow_feature_encoder_flops": encoder_flops}


def default_downscale(image_size: tuple[int, int]) -> int:
    """d for a flow-network input: `image_size / (112, 160)` when that is one integer (as `CUVOConfig`
    requires), else TartanVO's 4 (e.g. for a 288x544 input, pose input 72x136)."""
    try:
        return pose_downscale(image_size)
    except UserError:
        return DOWNSCALE


def model_summary(variant: str, flow_variant: str = "S", image_size: tuple[int, int] = NETWORK_SIZE,
                  flow_iters: int = 4, include_flow: bool = True, pose_config: PoseNetConfig | None = None,
                  width_multiplier: float = 1.0, downscale: int | None = None) -> dict:
    """Parameters and FLOPs of one variant (`baseline`, `context`, `uncertainty`, `full`).

    `image_size` is the flow-network input (H, W); the pose network runs at 1/`downscale` of it (None:
    `image_size / (112, 160)` when that is one integer, as `CUVOConfig.downscale`, else 4). `pose_config`
    (default `PoseNetConfig.for_variant(variant, width_multiplier=width_multiplier)`) sets the widths; give
    one or the other. Returns a dict with `variant`, `pose_params`, `pose_parts` (per block), `pose_flops`,
    `pose_macs`, `pose_input`, `downscale`, `widths`, and with `include_flow` also `flow_variant`,
    `flow_params`, `flow_flops`, `flow_macs`, `flow_iters`, `flow_input`, `flow_feature_encoder_flops` (one
    feature-encoder pass: what sequence mode saves per pair), `total_params`, `total_flops`, `total_macs`;
    `paper` holds Table V for comparison.
    """
    from cuvo.models.pose.posenet import PoseNet

    if pose_config is not None and width_multiplier != 1.0:
        raise UserError("model_summary: give pose_config or width_multiplier, not both")
    config = pose_config or PoseNetConfig.for_variant(variant, width_multiplier=width_multiplier)
    if config.variant != variant:
        raise ValueError(f"pose_config is the {config.variant!r} variant, not {variant!r}")
    H, W = (int(image_size[0]), int(image_size[1]))
    d = default_downscale((H, W)) if downscale is None else int(downscale)
    if d < 1 or H % d or W % d:
        raise UserError(f"model_summary: image size {H}x{W} is not a multiple of the downscale {d}")
    h, w = H // d, W // d
    with torch.device("meta"):
        net = PoseNet(config).eval()
        flow = torch.zeros(1, 2, h, w)
        k_layer = torch.zeros(1, 2, h, w)
        context = torch.zeros(1, config.context_channels, -(-H // 8), -(-W // 8))  # C at 1/8 of the flow input
        uncertainty = torch.zeros(1, 1, h, w)
    pose_flops = _flops(lambda: net(flow, k_layer, context, uncertainty))
    result = {
        "variant": variant,
        "pose_input": (h, w),
        "downscale": d,
        "widths": {"firstconv_channels": config.firstconv_channels, "stage_channels": config.stage_channels,
                   "stage_blocks": config.stage_blocks, "decoder_channels": config.decoder_channels},
        "pose_params": _count(net),
        "pose_parts": pose_parts(net),
        "pose_flops": pose_flops,
        "pose_macs": pose_flops // 2,
        "paper": dict(PAPER),
    }
    if include_flow:
        flow = _flow_summary(flow_variant, (H, W), flow_iters)
        result.update(
            flow,
            total_params=result["pose_params"] + flow["flow_params"],
            total_flops=pose_flops + flow["flow_flops"],
            total_macs=(pose_flops + flow["flow_flops"]) // 2,
        )
    return result


def config_summary(config, include_flow: bool = True) -> dict:
    """`model_summary` of a `CUVOConfig` (its variant, SEA-RAFT variant and iterations, image size and pose
    config), e.g. `config_summary(CUVOConfig(image_size=(224, 320), pose=PoseNetConfig.for_variant("full",
    width_multiplier=0.5)))`."""
    return model_summary(config.variant, flow_variant=config.flow_variant, image_size=config.image_size,
                         flow_iters=config.flow_iters, include_flow=include_flow, pose_config=config.pose,
                         downscale=config.downscale)


def summary_table(variants=VARIANTS, **kwargs) -> str:
    """A plain-text table of `model_summary` for each variant (parameters in M, FLOPs/MACs in G)."""
    rows = [model_summary(v, **kwargs) for v in variants]
    lines = [
        f"{'variant':<12}{'pose params':>13}{'flow params':>13}{'total params':>14}"
        f"{'pose GFLOP':>12}{'pose GMAC':>11}{'flow GMAC':>11}{'total GMAC':>12}",
    ]
    for r in rows:
        lines.append(
            f"{r['variant']:<12}{r['pose_params'] / 1e6:>12.3f}M{r.get('flow_params', 0) / 1e6:>12.3f}M"
            f"{r.get('total_params', r['pose_params']) / 1e6:>13.3f}M{r['pose_flops'] / 1e9:>12.3f}"
            f"{r['pose_macs'] / 1e9:>11.3f}{r.get('flow_macs', 0) / 1e9:>11.2f}{r.get('total_macs', 0) / 1e9:>12.2f}"
        )
    p = PAPER
    lines.append(
        f"{'paper full':<12}{p['pose_params'] / 1e6:>12.2f}M{p['flow_params'] / 1e6:>12.2f}M"
        f"{p['total_params'] / 1e6:>13.2f}M"
        f"{'':>12}{p['pose_flops'] / 1e9:>11.2f}{p['flow_flops'] / 1e9:>11.2f}{p['total_flops'] / 1e9:>12.2f}"
    )
    return "\n".join(lines)
