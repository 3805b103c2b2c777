"""Pre-training SEA-RAFT on synthetic rendered pairs (for the bundled CPU model only).

The paper uses SEA-RAFT's released weights, frozen. They cannot be downloaded here, so the bundled demo
model gets a flow network trained from scratch on our synthetic generator: rendered sequences with exact
flow (`cuvo.synthetic`), SEA-RAFT's own per-iteration MoL loss (`cuvo.models.flow.finetune`). Users
with the official weights should load those instead (`cuvo run --flow-weights FILE`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from cuvo.augment.photometric import CameraEffects
from cuvo.synthetic import SynthConfig, decode_mask, render_sequence
from cuvo.models.flow.finetune import make_optimizer, train_step
from cuvo.models.flow.metrics import endpoint_error

STYLES = ("handheld", "driving", "hover", "rotation")


@dataclass
class FlowPretrainConfig:
    """Synthetic SEA-RAFT pre-training."""

    size: tuple[int, int] = (224, 320)
    """(H, W) of the rendered pairs = the model's flow-network input size."""
    train_sequences: int = 24
    """Number of rendered training sequences (styles cycle through `STYLES`)."""
    frames_per_sequence: int = 12
    """Frames per sequence (pairs = frames - 1)."""
    val_sequences: int = 2
    """Held-out sequences (other seeds) for the EPE before/after."""
    steps: int = 600
    """Optimisation steps."""
    batch_size: int = 2
    """Pairs per step."""
    lr: float = 4e-4
    """Peak learning rate of the one-cycle schedule (SEA-RAFT's)."""
    iters: int = 4
    """Refinement iterations during training."""
    seed: int = 0
    """Seed of the scenes (sequence k uses seed + k) and of the pair order."""
    moving_objects: int = 1
    """Moving boxes per sequence."""
    time_budget_s: float | None = None
    """Stop early after this many seconds (the schedule still assumes `steps`)."""
    camera_effects: CameraEffects | None = None
    """Real-camera photometric effects drawn per training pair (`cuvo.augment.photometric`); None = clean
    renders. Held-out pairs are always clean."""


def render_pairs(config: FlowPretrainConfig, first_seed: int, count: int):
    """Render `count` sequences -> (images (P,2,3,H,W) float32, flows (P,2,H,W), valid (P,H,W))."""
    H, W = config.size
    images, flows, valids = [], [], []
    for k in range(count):
        synth = SynthConfig(
            frames=config.frames_per_sequence, seed=first_seed + k, style=STYLES[k % len(STYLES)],
            width=W, height=H, fx=W / 2, fy=W / 2, cx=W / 2, cy=H / 2, moving_objects=config.moving_objects,
        )
        seq = render_sequence(synth)
        frames = torch.from_numpy(seq.images).permute(0, 3, 1, 2).float()
        for i in range(len(seq.flows)):
            valid, _ = decode_mask(seq.masks[i])
            images.append(torch.stack([frames[i], frames[i + 1]]))
            flows.append(torch.from_numpy(seq.flows[i]).permute(2, 0, 1).contiguous())
            valids.append(torch.from_numpy(np.asarray(valid)))
    return torch.stack(images), torch.stack(flows), torch.stack(valids)


@torch.no_grad()
def evaluate_epe(model, images, flows, valid, iters: int = 4) -> float:
    """Mean end-point error (px) over valid pixels of the given pairs."""
    model.eval()
    errors = []
    for i in range(len(images)):
        out = model(images[i : i + 1, 0], images[i : i + 1, 1], iters=iters)
        errors.append(float(endpoint_error(out.flow, flows[i : i + 1], valid[i : i + 1])))
    return float(np.mean(errors))


def pretrain_flow(model, config: FlowPretrainConfig, log=print) -> dict:
    """Train `model` (a SEARAFT) in place on rendered pairs; returns {"epe_before", "epe_after", "steps", ...}."""
    t0 = time.time()
    train = render_pairs(config, config.seed, config.train_sequences)
    val = render_pairs(config, config.seed + 10_000, config.val_sequences)
    log(f"rendered {len(train[0])} training and {len(val[0])} held-out pairs in {time.time() - t0:.0f} s")
    epe_before = evaluate_epe(model, *val)
    optimizer, scheduler = make_optimizer(model, lr=config.lr, num_steps=config.steps)
    generator = torch.Generator().manual_seed(config.seed)
    effects_generator = torch.Generator().manual_seed(config.seed + 1)
    start = time.time()
    done = 0
    for step in range(config.steps):
        idx = torch.randint(len(train[0]), (config.batch_size,), generator=generator)
        images, flow, valid = train[0][idx], train[1][idx], train[2][idx]
        image1, image2 = images[:, 0], images[:, 1]
        if config.camera_effects is not None:
            image1, image2 = config.camera_effects.apply(image1, image2, effects_generator)
        stats = train_step(model, optimizer, image1, image2, flow, valid, iters=config.iters,
                           scheduler=scheduler)
        done = step + 1
        if step % 25 == 0:
            log(f"step {step}: loss {stats['loss']:.3f} epe {stats['epe']:.2f} ({time.time() - start:.0f} s)")
        if config.time_budget_s is not None and time.time() - start > config.time_budget_s:
            break
    epe_after = evaluate_epe(model, *val)
    return {"epe_before": epe_before, "epe_after": epe_after, "steps": done, "seconds": time.time() - start,
            "train_pairs": len(train[0]), "val_pairs": len(val[0])}


def main(argv=None) -> int:
    """`python -m cuvo.train.flow_pretrain --out FILE [--size HxW] [--steps N] [--budget-s S] [--seed S]`."""
    import argparse
    import json
    from pathlib import Path

    from safetensors.torch import save_file

    from cuvo.models.flow.searaft import build_searaft

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output .safetensors (SEA-RAFT-S state dict, official names)")
    parser.add_argument("--size", default="224x320", help="HxW of the training pairs")
    parser.add_argument("--steps", type=int, default=FlowPretrainConfig.steps)
    parser.add_argument("--batch-size", type=int, default=FlowPretrainConfig.batch_size)
    parser.add_argument("--train-sequences", type=int, default=FlowPretrainConfig.train_sequences)
    parser.add_argument("--budget-s", type=float, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lr", type=float, default=FlowPretrainConfig.lr, help="peak learning rate")
    parser.add_argument("--init", default=None, help="start from these SEA-RAFT-S weights (a previous run's output)")
    parser.add_argument("--camera-effects", action="store_true",
                        help="real-camera photometric effects on the training pairs (grayscale, noise, blur, "
                             "exposure, vignetting; cuvo.augment.photometric)")
    args = parser.parse_args(argv)
    height, width = (int(v) for v in args.size.lower().split("x"))
    config = FlowPretrainConfig(size=(height, width), steps=args.steps, batch_size=args.batch_size,
                                train_sequences=args.train_sequences, seed=args.seed, time_budget_s=args.budget_s,
                                lr=args.lr, camera_effects=CameraEffects() if args.camera_effects else None)
    torch.manual_seed(args.seed)
    if args.init:
        from cuvo.weights import load_searaft

        model = load_searaft(args.init, variant="S").train()
    else:
        model = build_searaft("S")
    result = pretrain_flow(model, config, log=lambda m: print(m, flush=True))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().clone().contiguous() for k, v in model.state_dict().items()}  # clone: bn3 aliases downsample.1
    save_file(state, str(out), metadata={"cuvo_flow_pretrain": json.dumps({**vars(args), **result})})
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
