"""TensorBoard at validation: flow, uncertainty and trajectory images and the hyperparameters, read back from
the event files with tensorboard's EventAccumulator."""

from __future__ import annotations

import io
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from cuvo.flow_viz import flow_to_rgb
from cuvo.report.maps import log_map_rgb
from cuvo.train.config import load_config
from cuvo.train.logging import HPARAM_METRICS
from cuvo.train.stage1 import Stage1Task
from cuvo.train.trainer import Trainer
from cuvo.train.validation import sequence_ate
from cuvo.train.visuals import pair_images, trajectory_image

pytestmark = pytest.mark.usefixtures("one_thread")

SMOKE1 = Path(__file__).resolve().parents[2] / "configs" / "smoke" / "stage1.yaml"
TINY = ["data.train.pairs=8", "data.val.pairs=2", "data.num_workers=0", "model.pose.use_uncertainty=true",
        "trainer.batch_size=4", "trainer.max_steps=2", "trainer.val_every=2", "trainer.ckpt_every=0",
        "trainer.log_every=1", "trainer.tensorboard=true", "trainer.threads=1", "trainer.progress=off",
        "augment.strategy=none", "validation.batch_size=8"]


def _png(event) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(event.encoded_image_string)).convert("RGB"))


def test_validation_writes_images_and_hparams(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    cfg = load_config(SMOKE1, TINY)
    task = Stage1Task(cfg)
    Trainer(cfg, task, run_dir=tmp_path / "run").fit()

    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"), size_guidance={"images": 0, "scalars": 0})
    events.Reload()
    tags = events.Tags()
    assert {"val/flow", "val/uncertainty_T", "val/uncertainty_R", "val/trajectory"} <= set(tags["images"])
    assert "val/flow_uncertainty" not in tags["images"]  # stage 1 has no SEA-RAFT
    for tag in ("val/flow", "val/uncertainty_T", "val/uncertainty_R", "val/trajectory"):
        assert [e.step for e in events.Images(tag)] == [0, 2]  # at every validation: the start and the end

    # the flow image is the first held-out pair's flow input in the Middlebury colours, pixel for pixel
    first = task.prepare(task.val_dataset()[0])
    np.testing.assert_array_equal(_png(events.Images("val/flow")[0]), flow_to_rgb(first["flow_input"]))
    assert _png(events.Images("val/flow")[0]).shape == (112, 160, 3)  # the pose input: 448x640 / 4
    u_t = _png(events.Images("val/uncertainty_T")[0])
    assert u_t.shape == (112, 160, 3) and u_t.std() > 0
    trajectory = _png(events.Images("val/trajectory")[-1])
    assert trajectory.shape == (450, 500, 3)
    assert ((trajectory < 200).any(axis=2)).mean() > 0.02  # axes, two paths and a legend on white

    # hparams: every config key, judged by the validation metrics, in the run's own event files
    hparams = events.PluginTagToContent("hparams")
    experiment = plugin_data_pb2.HParamsPluginData.FromString(hparams["_hparams_/experiment"]).experiment
    assert [m.name.tag for m in experiment.metric_infos] == list(HPARAM_METRICS)
    start = plugin_data_pb2.HParamsPluginData.FromString(hparams["_hparams_/session_start_info"]).session_start_info
    assert start.hparams["trainer.batch_size"].number_value == 4
    assert start.hparams["optim.lr"].number_value == pytest.approx(1e-3)
    assert start.hparams["model.pose.use_uncertainty"].number_value == 1  # torch writes booleans as numbers
    assert start.hparams["augment.strategy"].string_value == "none"
    assert {"val/loss", "val/ate"} <= set(tags["scalars"])


def test_the_trajectory_image_states_the_validation_ate():
    """The top view draws the sequence under the validation ATE's protocol: the ATE in its legend is the
    logged one."""
    rng = np.random.default_rng(0)
    n = 9
    T_w_c = np.tile(np.eye(4), (n, 1, 1))
    T_w_c[:, 2, 3] = np.arange(n) * 1.5
    T_w_c[:, 0, 3] = np.sin(np.arange(n))
    pairs = [{"x": torch.zeros(1)} for _ in range(n - 1)]
    preds = torch.from_numpy(rng.normal(0, 0.3, size=(n - 1, 6))).float()
    preds[:, 2] += 1.0
    calls = iter(range(n))

    def predict(batch):
        start = next(calls) * 32
        return preds[start:start + len(batch["x"])]

    seq = SimpleNamespace(name="s", pairs=pairs, T_w_c=torch.from_numpy(T_w_c))
    image, ate = trajectory_image(predict, seq)
    assert image.dtype == np.uint8 and image.ndim == 3
    assert ate == pytest.approx(sequence_ate(preds, seq.T_w_c), rel=1e-9)


def test_stage2_outputs_give_the_flow_uncertainty_image():
    u = torch.exp(torch.linspace(-2, 2, 6 * 8)).reshape(1, 1, 6, 8)
    flow = torch.zeros(2, 6, 8)
    flow[0] = 1.0
    output = SimpleNamespace(uncertainty=u, uncertainty_T=None, uncertainty_R=None)
    images = pair_images(flow, output)
    assert set(images) == {"flow", "flow_uncertainty"}
    np.testing.assert_array_equal(images["flow_uncertainty"], log_map_rgb(u[0, 0])[0])
    assert (images["flow"] == flow_to_rgb(flow)).all()
