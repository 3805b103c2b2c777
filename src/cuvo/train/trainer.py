"""The training loop shared by both stages.

A stage supplies a `Task` (`cuvo.train.stage1.Stage1Task`, `cuvo.train.stage2.Stage2Task`): the model, how to
prepare a sample into network inputs, how to predict the pose encoding from a batch, and the data. `Trainer`
does the rest:

- data: `EpochBatchSampler` (seeded order, per-rank shards, mid-epoch resume) over a `KeyedViews` dataset
  (per-sample augmentation seeds), DataLoader workers seeded from (seed, epoch, rank, worker);
- the step: views through the network (one batched forward, or chunked), the analogous loss
  `λ0·L0 + Σ λn·L'_n` (or one step per view for loss mode "separate"), bf16 autocast (`trainer.amp`; the loss and
  the geometry in float32, the master weights and AdamW state in float32), backward, a non-finite guard (a step whose loss or gradient norm is NaN/inf on
  any rank is skipped on every rank, counted, reported; `trainer.max_bad_steps` consecutive ones abort with
  an error), gradient clipping, AdamW, MultiStepLR;
- validation every `trainer.val_every` steps on rank 0 (held-out loss, direction and rotation errors, ATE on
  held-out sequences), metrics to TensorBoard + CSV/JSON, a progress bar with samples/s and ETA;
- checkpoints every `trainer.ckpt_every` steps, at each epoch end and at the end (rank 0, atomic, see
  `cuvo.train.checkpoint`); SIGINT/SIGTERM write a checkpoint before stopping;
- `resume`: model, optimizer, scheduler, RNG states, the epoch and the position inside it are restored, so
  the resumed run computes the same steps as an uninterrupted one.

The stage interface and the result are in `cuvo.train.task`, the run's position, throughput window and
signal flag in `cuvo.train.run_state`; `fit` below is the loop, its parts the methods after it.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset

from cuvo.data.loading import WorkerInit, seed_everything
from cuvo.errors import UserError
from cuvo.losses import analogous_loss, pose_loss
from cuvo.train import checkpoint as ckpt_io
from cuvo.train.config import TrainConfig, augment_names, dump_yaml, view_weights
from cuvo.train.data import KeyedViews, ViewBatch, collate_views
from cuvo.train.distributed import (
    DistInfo,
    all_reduce_sum,
    any_rank,
    barrier,
    init_distributed,
    rank_seed,
    device_for_rank,
    unwrap,
    wrap_ddp,
)
from cuvo.train.logging import MetricsLogger, Progress, flatten_hparams
from cuvo.train.run_state import StopSignal, ThroughputWindow, TrainPosition
from cuvo.train.sampling import EpochBatchSampler
from cuvo.train.task import RunResult, Task
from cuvo.train.validation import HeldOutSequence, batched, evaluate_pairs, evaluate_sequences
from cuvo.train.views import forward_views
from cuvo.train.visuals import validation_images


__all__ = ["RunResult", "Task", "Trainer", "TrainingError"]


class TrainingError(UserError):
    """Training cannot go on (too many bad steps or bad samples); the message says why and where."""


@dataclass
class _Run:
    """What one `Trainer.fit` works with, built by `Trainer._start`."""

    model: nn.Module
    train_module: nn.Module  # the model as trained: DDP-wrapped and/or compiled
    params: list
    optimizer: torch.optim.Optimizer
    scheduler: Any
    dataset: Dataset
    sampler: EpochBatchSampler
    steps_per_epoch: int
    total_steps: int
    val_items: list | None
    val_seqs: list[HeldOutSequence]
    logger: MetricsLogger
    progress: Progress
    result: RunResult
    config_yaml: str
    position: TrainPosition
    bad_log: Path
    window: ThroughputWindow
    """Throughput and mean loss since the last logged step (a checkpoint keeps its loss part)."""


@contextmanager
def torch_settings(cfg: TrainConfig) -> Iterator[None]:
    """The config's `trainer.threads` and `trainer.deterministic` within the block; the caller's own settings
    afterwards (a grid of runs, a notebook or the test suite keeps its thread count)."""
    threads = torch.get_num_threads()
    deterministic = (torch.are_deterministic_algorithms_enabled(),
                     torch.is_deterministic_algorithms_warn_only_enabled())
    if cfg.trainer.threads:
        torch.set_num_threads(cfg.trainer.threads)
    if cfg.trainer.deterministic:
        torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic[0], warn_only=deterministic[1])


class Trainer:
    """Runs one training run of `task` (see the module docstring).

    Args:
        cfg: the resolved config.
        task: the stage's task.
        run_dir: the run folder (default `<cfg.output_dir>/<cfg.name>`).
        resume: a checkpoint / run folder to continue from (None = fresh run; "auto" = the run folder's newest
            checkpoint if there is one).
        dist_info: the process-group info (default: from the torchrun environment).
    """

    def __init__(self, cfg: TrainConfig, task: Task, run_dir: str | Path | None = None,
                 resume: str | Path | None = None, dist_info: DistInfo | None = None):
        self.cfg = cfg
        self.task = task
        self.info = dist_info or init_distributed(cfg.trainer.device, cfg.distributed.backend,
                                                  cfg.distributed.timeout_s)
        self.device = device_for_rank(cfg.trainer.device, self.info)
        self.run_dir = Path(run_dir) if run_dir is not None else Path(cfg.output_dir) / cfg.name
        self.resume = resume
        # "auto" keeps CPU runs in float32, so CPU results stay comparable with earlier runs; "bf16" asks for
        # autocast on either device (on CPUs with AMX / AVX-512-BF16 the matrix work runs in bf16 units)
        self.amp = cfg.trainer.amp == "bf16" or (cfg.trainer.amp == "auto" and self.device.type == "cuda")
        self.weights = view_weights(cfg.augment)
        self.loss_mode = cfg.augment.loss_mode if augment_names(cfg.augment.strategy) else "analogous"

    # ------------------------------------------------------------------------------------------- set-up

    def _autocast(self):
        if self.amp:
            return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
        return nullcontext()

    def _make_loader(self, dataset: Dataset, sampler, epoch: int, workers: int) -> DataLoader:
        d = self.cfg.data
        pin = d.pin_memory if d.pin_memory is not None else self.device.type == "cuda"
        kwargs: dict[str, Any] = {}
        if workers > 0:
            kwargs["prefetch_factor"] = d.prefetch_factor
            kwargs["worker_init_fn"] = WorkerInit(self.cfg.seed, epoch, self.info.rank)
            kwargs["persistent_workers"] = False
        return DataLoader(dataset, batch_sampler=sampler, num_workers=workers, collate_fn=collate_views,
                          pin_memory=pin, **kwargs)

    def _check_run_dir(self) -> None:
        existing = ckpt_io.list_checkpoints(ckpt_io.checkpoints_dir(self.run_dir))
        if existing and self.resume is None:
            raise UserError(f"{self.run_dir} already holds checkpoints (newest {existing[-1].name}); resume it with "
                            f"--resume {self.run_dir}, or choose another run name/output folder")

    def _build_optimizer(self, params):
        o = self.cfg.optim
        optimizer = torch.optim.AdamW(params, lr=o.lr, betas=tuple(o.betas), eps=o.eps, weight_decay=o.weight_decay)
        scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=list(o.milestones), gamma=o.gamma)
        return optimizer, scheduler

    # ------------------------------------------------------------------------------------------- the run

    def fit(self) -> RunResult:
        """Train until `trainer.epochs` / `trainer.max_steps` or a signal; returns the `RunResult`. The torch
        settings the config asks for (`trainer.threads`, `trainer.deterministic`) hold during the run only."""
        with torch_settings(self.cfg):
            return self._fit()

    def _fit(self) -> RunResult:
        cfg, info = self.cfg, self.info
        resume_ckpt = self._resume_checkpoint()
        run = self._start(resume_ckpt)
        position = run.position
        if resume_ckpt is None and cfg.trainer.val_every > 0:
            self._validate_and_log(run)  # the starting point of the held-out curves
        stop_reason = "completed"
        with StopSignal() as stopper:
            while position.epoch < cfg.trainer.epochs and position.step < run.total_steps:
                run.sampler.set_epoch(position.epoch, position.batch_in_epoch)
                loader = self._make_loader(run.dataset, run.sampler, position.epoch, cfg.data.num_workers)
                iterator = iter(loader)
                while True:
                    t0 = time.perf_counter()
                    try:
                        batch: ViewBatch = next(iterator)
                    except StopIteration:
                        break
                    t_data = time.perf_counter() - t0
                    self._report_bad(batch, position.counters, run.bad_log, run.progress)
                    loss_value, grad_norm, view_terms, skipped = self._step(run.train_module, run.model,
                                                                            run.optimizer, run.params, batch)
                    if cfg.optim.milestone_unit == "step":
                        run.scheduler.step()
                    position.count_step()
                    self._count_skipped(run, skipped, view_terms)
                    run.result.losses.append(loss_value)
                    window = run.window
                    window.add(batch.size * info.world_size, time.perf_counter() - t0, t_data, loss_value)
                    if info.is_main:
                        run.progress.update(1, loss=loss_value, sps=f"{window.samples_per_s:.1f}",
                                            wait=f"{100 * window.wait_fraction:.0f}%")
                    if position.step % max(cfg.trainer.log_every, 1) == 0 or position.step == run.total_steps:
                        self._log_train(run, window, grad_norm, view_terms)
                        run.window = ThroughputWindow()
                    end_of_epoch = position.close_epoch(run.steps_per_epoch)
                    if end_of_epoch and cfg.optim.milestone_unit == "epoch":
                        run.scheduler.step()
                    val_now = (cfg.trainer.val_every > 0 and position.step % cfg.trainer.val_every == 0) or \
                        (cfg.trainer.val_every == 0 and end_of_epoch)
                    if val_now and position.step < run.total_steps:
                        self._validate_and_log(run)
                    stop_now = any_rank(stopper.received is not None, info, self._flag_device())
                    ckpt_now = (cfg.trainer.ckpt_every > 0 and position.step % cfg.trainer.ckpt_every == 0) or \
                        (end_of_epoch and cfg.trainer.ckpt_epochs > 0 and position.epoch % cfg.trainer.ckpt_epochs == 0)
                    if position.step >= run.total_steps:
                        stop_reason = "max_steps" if position.epoch < cfg.trainer.epochs else "completed"
                        break
                    if stop_now:  # the checkpoint is written once, after the loop
                        stop_reason = "signal"
                        break
                    if ckpt_now:
                        self._save(run, "epoch" if end_of_epoch else "periodic")
                    if end_of_epoch:
                        break
                del iterator, loader
                if stop_reason == "signal" or position.step >= run.total_steps:
                    break
        if stop_reason != "signal":
            self._validate_and_log(run)
        self._save(run, "final" if stop_reason != "signal" else "signal")
        run.progress.close()
        run.logger.close()
        result = self._finish(run, stop_reason)
        if stop_reason == "signal":
            raise KeyboardInterrupt(f"stopped by signal {stopper.received} after step {position.step}; "
                                    f"checkpoint {result.final_checkpoint}")
        return result

    def validate_checkpoint(self, checkpoint: str | Path) -> dict[str, float]:
        """The held-out metrics of a checkpoint (folder or run folder) with this config's held-out data and the
        current metric code, without training (single process)."""
        from cuvo.models.state_dict import load_strict

        ckpt = ckpt_io.load_checkpoint(checkpoint)
        model = self.task.build_model()
        load_strict(model, ckpt.model, what=f"model of checkpoint {ckpt.path}")
        model.to(self.device)
        items, seqs = self._held_out()
        return self._validate(model, items, seqs)

    # ------------------------------------------------------------------------------------------- the run's parts

    def _resume_checkpoint(self):
        """The checkpoint to resume from (None for a fresh run, whose folder must not hold checkpoints)."""
        resume_ckpt = None
        if self.resume is not None:
            if str(self.resume) == "auto":
                found = ckpt_io.list_checkpoints(ckpt_io.checkpoints_dir(self.run_dir))
                resume_ckpt = ckpt_io.load_checkpoint(found[-1]) if found else None
            else:
                resume_ckpt = ckpt_io.load_checkpoint(self.resume)
        elif self.info.is_main:
            self._check_run_dir()
        barrier(self.info)
        return resume_ckpt

    def _start(self, resume_ckpt) -> _Run:
        """Model, optimizer, data, held-out data, logger and progress bar; restored from `resume_ckpt`."""
        cfg, info = self.cfg, self.info
        seed_everything(rank_seed(cfg.seed, 0))  # identical initial weights on every rank
        model = self.task.build_model()
        if resume_ckpt is None:
            self.task.init_weights(model)
        else:
            from cuvo.models.state_dict import load_strict

            load_strict(model, resume_ckpt.model, what=f"model of checkpoint {resume_ckpt.path}")
        model.to(self.device)
        if cfg.trainer.channels_last:
            model.to(memory_format=torch.channels_last)
        params = list(self.task.trainable_parameters(model))
        optimizer, scheduler = self._build_optimizer(params)

        position = TrainPosition()
        window = ThroughputWindow()
        if resume_ckpt is not None:
            st = resume_ckpt.state
            window = ThroughputWindow.from_loss_state(st.get("loss_window"))
            optimizer.load_state_dict(st["optimizer"])
            scheduler.load_state_dict(st["scheduler"])
            position = TrainPosition.from_state(st)
            rng = st.get("rng_per_rank", {}).get(str(info.rank), st.get("rng"))
            if rng is not None:
                ckpt_io.set_rng_state(rng)
        else:
            seed_everything(rank_seed(cfg.seed, info.rank))

        train_module = wrap_ddp(model, info, self.device, find_unused=self.task.has_unused_parameters())
        if cfg.trainer.compile:
            train_module = torch.compile(train_module)

        views_fn = self.task.views_fn() if augment_names(cfg.augment.strategy) else None
        dataset = KeyedViews(self.task.train_dataset(), views_fn, self.task.prepare, seed=cfg.seed,
                             pick_one=self.loss_mode == "random")
        sampler = EpochBatchSampler(len(dataset), cfg.trainer.batch_size, seed=cfg.seed, shuffle=True,
                                    drop_last=True, rank=info.rank, world_size=info.world_size)
        total_steps = sampler.batches_per_epoch * cfg.trainer.epochs
        if cfg.trainer.max_steps is not None:
            total_steps = min(total_steps, cfg.trainer.max_steps)

        val_items, val_seqs = self._held_out() if info.is_main else (None, [])  # rank 0 validates
        logger = MetricsLogger(self.run_dir, enabled=info.is_main, tensorboard=cfg.trainer.tensorboard,
                               resume_step=position.step if resume_ckpt is not None else None)
        config_yaml = dump_yaml(cfg)
        if info.is_main:
            (self.run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
            ckpt_io.atomic_write_text(self.run_dir / "config.yaml", config_yaml)
            if resume_ckpt is None:
                logger.log_text("config", f"```\n{config_yaml}\n```")
                logger.log_hparams(flatten_hparams(cfg.to_dict()))
        progress = Progress(total_steps, initial=position.step, mode=cfg.trainer.progress, enabled=info.is_main,
                            desc=f"stage {self.task.stage}")
        if resume_ckpt is not None:
            progress.write(f"resumed from {resume_ckpt.path} at step {position.step} of {total_steps} "
                           f"(epoch {position.epoch}, batch {position.batch_in_epoch} of {sampler.batches_per_epoch})")
        result = RunResult(run_dir=self.run_dir, final_checkpoint=resume_ckpt.path if resume_ckpt else None,
                           step=position.step, epoch=position.epoch)
        return _Run(model=model, train_module=train_module, params=params, optimizer=optimizer, scheduler=scheduler,
                    dataset=dataset, sampler=sampler, steps_per_epoch=sampler.batches_per_epoch,
                    total_steps=total_steps, val_items=val_items, val_seqs=val_seqs, logger=logger,
                    progress=progress, result=result, config_yaml=config_yaml, position=position,
                    bad_log=self.run_dir / "bad_samples.jsonl", window=window)

    def _save(self, run: _Run, reason: str) -> None:
        """A checkpoint of the run at its position (rank 0 writes it; every rank takes part)."""
        info, position = self.info, run.position
        state = {"optimizer": run.optimizer.state_dict(), "scheduler": run.scheduler.state_dict(),
                 **position.state(), "reason": reason, "world_size": info.world_size,
                 "loss_window": run.window.loss_state()}
        rngs = _gather_rng(info)
        if info.is_main:
            state["rng"] = rngs["0"]
            state["rng_per_rank"] = rngs
            meta = {"epoch": position.epoch, "batch_in_epoch": position.batch_in_epoch, "reason": reason,
                    "stage": self.task.stage, "name": self.cfg.name, "train_metrics": run.result.train_metrics,
                    "val_metrics": run.result.val_metrics}
            path = ckpt_io.save_checkpoint(ckpt_io.checkpoints_dir(self.run_dir), step=position.step,
                                           model_state=unwrap(run.model).state_dict(), state=state,
                                           config_yaml=run.config_yaml, meta=meta, keep=self.cfg.trainer.keep_checkpoints)
            run.result.final_checkpoint = path
        barrier(info)

    def _validate_and_log(self, run: _Run) -> None:
        """Held-out metrics on rank 0: logged, kept in the result, one line under the progress bar."""
        if self.info.is_main and (run.val_items or run.val_seqs):
            metrics = self._validate(run.model, run.val_items, run.val_seqs)
            run.logger.log(run.position.step, {k: v for k, v in metrics.items() if k != "pairs"}, split="val",
                           epoch=run.position.epoch)
            if run.logger.writes_tensorboard:
                run.logger.log_images(run.position.step, validation_images(
                    self.task, run.model, run.val_items, run.val_seqs, self.device, self._autocast,
                    self.cfg.validation.batch_size))
            run.result.val_metrics = metrics
            run.result.val_history.append({"step": run.position.step, **metrics})
            if "loss" in metrics:
                extra = f", dir err {metrics['trans_dir_err_deg']:.2f} deg" if "trans_dir_err_deg" in metrics else ""
                ate = f", ATE {metrics['ate']:.4f} m" if "ate" in metrics else ""
                run.progress.write(f"step {run.position.step}: val loss {metrics['loss']:.4f}{extra}{ate}")
        barrier(self.info)

    def _count_skipped(self, run: _Run, skipped: bool, view_terms: dict) -> None:
        """Count a skipped step; too many in a row write a checkpoint and raise `TrainingError`."""
        counters, step = run.position.counters, run.position.step
        if not skipped:
            counters["consecutive_bad"] = 0
            return
        counters["bad_steps"] += 1
        counters["consecutive_bad"] += 1
        if self.info.is_main:
            why = "every sample of the batch was bad" if view_terms.get("empty_batch") else "non-finite loss or gradient"
            run.progress.write(f"step {step}: skipped ({why}; {counters['bad_steps']} skipped so far)")
        if counters["consecutive_bad"] >= self.cfg.trainer.max_bad_steps:
            self._save(run, "bad_steps")
            raise TrainingError(
                f"{counters['consecutive_bad']} consecutive steps had a non-finite loss or gradient "
                f"(last at step {step}, epoch {run.position.epoch}); stopping. Lower optim.lr, check the data "
                f"(bad samples are listed in {run.bad_log}), or raise trainer.max_bad_steps")

    def _log_train(self, run: _Run, window: ThroughputWindow, grad_norm: float, view_terms: dict) -> None:
        counters = run.position.counters
        metrics = {
            "loss": window.mean_loss,
            "lr": run.optimizer.param_groups[0]["lr"],
            "grad_norm": grad_norm,
            "samples_per_s": window.samples_per_s,
            "data_wait_fraction": window.wait_fraction,
            "bad_steps": counters["bad_steps"],
            "bad_samples": counters["bad_samples"],
        }
        metrics.update({k: v for k, v in view_terms.items() if k != "empty_batch"})
        if self.device.type == "cuda":
            metrics["peak_memory_gb"] = torch.cuda.max_memory_allocated(self.device) / 2**30
        run.logger.log(run.position.step, metrics, split="train", epoch=run.position.epoch)
        run.result.train_metrics = metrics

    def _finish(self, run: _Run, stop_reason: str) -> RunResult:
        """The result's final fields, and `summary.json` on rank 0."""
        result, position = run.result, run.position
        result.step, result.epoch, result.stopped = position.step, position.epoch, stop_reason
        result.bad_steps, result.bad_samples = position.counters["bad_steps"], position.counters["bad_samples"]
        if self.info.is_main:
            summary = {"step": position.step, "epoch": position.epoch, "stopped": stop_reason,
                       "bad_steps": result.bad_steps, "bad_samples": result.bad_samples, "train": result.train_metrics,
                       "val": result.val_metrics,
                       "final_checkpoint": str(result.final_checkpoint) if result.final_checkpoint else None}
            ckpt_io.atomic_write_text(self.run_dir / "summary.json", json.dumps(summary, indent=2, default=str))
        return result

    # ------------------------------------------------------------------------------------------- pieces

    def _flag_device(self):
        return self.device if self.info.backend == "nccl" else "cpu"

    def _step(self, train_module, model, optimizer, params, batch: ViewBatch):
        """One iteration; returns (loss, grad_norm, per-view terms, skipped)."""
        cfg, info = self.cfg, self.info
        empty = any_rank(not batch.views or batch.good == 0, info, self._flag_device())
        if empty:
            return float("nan"), float("nan"), {"empty_batch": 1.0}, True
        batch = batch.to(self.device, non_blocking=True)
        model.train()
        weight = batch.sample_weight

        def predict(b):
            with self._autocast():
                return self.task.predict(train_module, b).float()

        terms: dict[str, float] = {}
        names = ("original",) + augment_names(cfg.augment.strategy)
        if self.loss_mode == "separate" and len(batch.views) > 1:
            total, norm, skipped_any = 0.0, 0.0, False
            for v, view in enumerate(batch.views):
                optimizer.zero_grad(set_to_none=True)
                pred = predict(view)
                loss = pose_loss(pred, view["target"], cfg.loss.eps, cfg.loss.trans_weight, cfg.loss.rot_weight,
                                 weight, cfg.loss.trans_distance)
                value = self.weights[v] * loss.total
                ok, gnorm = self._backward_and_step(value, optimizer, params)
                skipped_any |= not ok
                total += float(value.detach())
                norm = gnorm
                terms[f"loss_{names[v]}"] = float(loss.total.detach())
            return total, norm, terms, skipped_any

        optimizer.zero_grad(set_to_none=True)
        preds = forward_views(predict, batch.views, batched=cfg.augment.batched_forward,
                              max_batch=cfg.augment.max_forward_batch)
        targets = [view["target"] for view in batch.views]
        weights = self.weights if self.loss_mode == "analogous" else (1.0,)
        joint = analogous_loss(preds, targets, weights[:len(preds)], cfg.loss.eps, cfg.loss.trans_weight,
                               cfg.loss.rot_weight, weight, cfg.loss.trans_distance)
        ok, gnorm = self._backward_and_step(joint.total, optimizer, params)
        value = float(joint.total.detach())
        if len(joint.views) > 1:
            for v, term in enumerate(joint.views):
                terms[f"loss_{names[v]}"] = float(term.total.detach())
        terms["loss_trans"] = float(joint.views[0].trans.detach())
        terms["loss_rot"] = float(joint.views[0].rot.detach())
        return (value if ok else float("nan")), gnorm, terms, not ok

    def _backward_and_step(self, loss: torch.Tensor, optimizer, params) -> tuple[bool, float]:
        """Backward, check, clip, step; returns (stepped, grad norm). Skips on every rank together."""
        info = self.info
        local_bad = not bool(torch.isfinite(loss.detach()))
        # backward even for a non-finite loss: under DDP every rank must take part in the gradient all-reduce;
        # the NaN/inf gradients it spreads make every rank see a non-finite norm and skip together
        loss.backward()
        max_norm = self.cfg.optim.grad_clip if self.cfg.optim.grad_clip else float("inf")
        grads = [p for p in params if p.grad is not None]
        norm = torch.nn.utils.clip_grad_norm_(grads, max_norm, error_if_nonfinite=False) if grads \
            else torch.zeros(())
        bad = any_rank(local_bad or not bool(torch.isfinite(norm)), info, self._flag_device())
        if bad:
            optimizer.zero_grad(set_to_none=True)
            return False, float("nan")
        optimizer.step()
        return True, float(norm)

    def _report_bad(self, batch: ViewBatch, counters: dict, bad_log: Path, progress: Progress) -> None:
        info = self.info
        local = torch.tensor([float(len(batch.bad)), float(batch.size)], device=self._flag_device())
        total = all_reduce_sum(local, info).cpu()
        counters["bad_samples"] += int(total[0])
        counters["samples_seen"] += int(total[1])
        if batch.bad:
            with open(bad_log if info.is_main else bad_log.with_name(f"bad_samples.rank{info.rank}.jsonl"), "a") as fh:
                for report in batch.bad:
                    fh.write(json.dumps(report) + "\n")
            for report in batch.bad[:3]:
                message = f"bad sample skipped: {report['where']}: {report['error']}"
                if info.is_main:
                    progress.write(message)
                else:
                    print(f"[rank {info.rank}] {message}", file=sys.stderr, flush=True)
        seen = counters["samples_seen"]
        limit = self.cfg.data.max_bad_fraction
        if counters["bad_samples"] and seen >= 50 and counters["bad_samples"] > limit * seen:
            raise TrainingError(f"{counters['bad_samples']} of {seen} training samples were bad (more than "
                                f"data.max_bad_fraction={limit}); see {bad_log} for the files and errors")
        if batch.bad and len(batch.bad) == batch.size and seen < 50 and counters["bad_samples"] >= seen:
            first = batch.bad[0]
            if counters["bad_samples"] >= 3 * max(1, self.cfg.trainer.batch_size // info.world_size):
                raise TrainingError(f"every training sample so far was bad, e.g. {first['where']}: {first['error']}")

    def _held_out(self) -> tuple[list[dict] | None, list[HeldOutSequence]]:
        """Prepared held-out pairs (no augmentation) and sequences, on rank 0."""
        val_ds = self.task.val_dataset()
        items = None
        if val_ds is not None and len(val_ds) > 0:
            count = len(val_ds)
            if self.cfg.validation.max_pairs is not None:
                count = min(count, self.cfg.validation.max_pairs)
            keyed = KeyedViews(val_ds, None, self.task.prepare, seed=self.cfg.seed)
            items, bad = [], []
            for i in range(count):
                item = keyed[(0, i)]
                if item.views is None:
                    bad.append(f"{item.where}: {item.error}")
                else:
                    items.append(item.views[0])
            if bad:
                print(f"warning: {len(bad)} held-out pairs skipped, e.g. {bad[0]}", file=sys.stderr)
        seqs = self.task.val_sequences() if self.cfg.validation.ate else []
        return items, seqs

    @torch.no_grad()
    def _validate(self, model, items, seqs) -> dict[str, float]:
        module = unwrap(model)
        was_training = module.training
        module.eval()

        def predict(b):
            b = {k: v.to(self.device) for k, v in b.items()}
            with self._autocast():
                return self.task.predict(module, b).float()

        metrics: dict[str, float] = {}
        if items:
            metrics.update(evaluate_pairs(predict, batched(items, self.cfg.validation.batch_size), self.cfg.loss.eps,
                                          self.cfg.loss.trans_weight, self.cfg.loss.rot_weight,
                                          self.cfg.loss.trans_distance))
        if seqs:
            metrics.update(evaluate_sequences(predict, seqs, self.cfg.validation.batch_size))
        module.train(was_training)
        return metrics


def _gather_rng(info: DistInfo) -> dict[str, Any]:
    """Every rank's RNG states on rank 0 ({str(rank): state})."""
    state = ckpt_io.rng_state()
    if not info.distributed:
        return {"0": state}
    import torch.distributed as dist

    gathered = [None] * info.world_size if info.is_main else None
    dist.gather_object(state, gathered, dst=0)
    return {str(r): s for r, s in enumerate(gathered)} if info.is_main else {}

