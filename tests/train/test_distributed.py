"""DDP: `torchrun --nproc_per_node 2 -m cuvo train` (gloo, CPU) ends with the same parameters as one process
with the same global batch."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cuvo.train.checkpoint import load_checkpoint
from cuvo.train.sampling import EpochBatchSampler

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

# Adam's first steps are sign-like (m/sqrt(v) = ±1 where the gradient is tiny), so float-level differences
# between an all-reduced mean and a single-process mean flip some updates by ±2·lr. With eps = 1 AdamW moves
# each weight by lr·m/(sqrt(v)+1) ≈ lr·m: a well-conditioned comparison of the gradients DDP computes.
ARGS = [
    "data.train.pairs=8", "data.val.pairs=2", "data.val_sequences=null", "data.num_workers=0",
    "trainer.batch_size=4", "trainer.epochs=1", "trainer.val_every=0",
    "trainer.ckpt_every=0", "trainer.tensorboard=false", "trainer.threads=1", "trainer.progress=off",
    "trainer.log_every=1", "optim.lr=0.05", "optim.eps=1.0", "optim.grad_clip=null",
    "augment.strategy=hmirror", "distributed.backend=gloo", "trainer.device=cpu",
]


def test_sampler_shards_cover_the_global_batch():
    whole = EpochBatchSampler(20, 8, seed=3, world_size=1)
    parts = [EpochBatchSampler(20, 8, seed=3, rank=r, world_size=2) for r in range(2)]
    for s in [whole, *parts]:
        s.set_epoch(4)
    for joint, a, b in zip(whole, *parts):
        assert sorted(joint) == sorted(a + b) and len(a) == len(b) == 4
    resumed = EpochBatchSampler(20, 8, seed=3)
    resumed.set_epoch(4, start_batch=1)
    assert list(resumed) == list(whole)[1:]


@pytest.mark.slow
@pytest.mark.parametrize("weight_init,steps", [("pytorch", 2), ("he", 1)])
def test_two_gloo_processes_match_one_process(tmp_path, weight_init, steps):
    """With the "he" init (zero biases) the ReLUs that see exactly-zero inputs (zeroed invalid flow) sit on
    their kink after init, and after one update float noise between an all-reduced and a single-process
    gradient decides their side (measured: 6e-8 after step 1, 1e-3 after step 2). So "he" is compared after
    one step and PyTorch's init (random biases, no ties) after two."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    args = [*ARGS, f"model.pose.weight_init={weight_init}", f"trainer.max_steps={steps}"]
    single = tmp_path / "single"
    ddp = tmp_path / "ddp"
    base = ["train", "--config", str(CONFIGS / "smoke/stage1.yaml")]
    subprocess.run([sys.executable, "-m", "cuvo", *base, "--run-dir", str(single), *args], check=True, env=env,
                   timeout=600, capture_output=True)
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           "-m", "cuvo", *base, "--run-dir", str(ddp), *args], env=env, timeout=600,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = load_checkpoint(single), load_checkpoint(ddp)
    assert a.step == b.step == steps and b.state["world_size"] == 2
    assert set(b.state["rng_per_rank"]) == {"0", "1"}
    diff = max(float((a.model[k] - b.model[k]).abs().max()) for k in a.model)
    assert diff < 1e-5
    # the parameters did move: the comparison is not trivial
    from cuvo.models.pose.config import PoseNetConfig
    from cuvo.models.pose.posenet import PoseNet
    from cuvo.data.loading import seed_everything
    from cuvo.train.distributed import rank_seed

    seed_everything(rank_seed(0, 0))
    init = PoseNet(dataclasses.replace(PoseNetConfig.for_variant("baseline"), weight_init=weight_init)).state_dict()
    moved = max(float((a.model[k] - init[k]).abs().max()) for k in init)
    assert moved > 1e-3
    # only rank 0 logged and checkpointed
    assert (ddp / "metrics.csv").is_file() and not list(ddp.glob("*rank1*"))
