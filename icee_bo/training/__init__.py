"""Training loop for ICEE models: data from the prior, two objectives, resumable.

Objectives (``TrainConfig.objective``):

* ``sparse`` is the paper's: at a history H_t the behaviour policy took action a_t,
  whose return-to-go is c_t. The loss is ``-w_t log p(a_t | c_t, H_t)`` with
  ``p(. | c, H)`` a softmax over the unevaluated candidates and
  ``w_t = U(a_t) / π(a_t)`` (``weighting="importance"``) or 1 (``"none"``, ICEE-biased).
  Weighted, its optimum is ``p(a | c, H) = U(a) P(c | a, H) / Σ_a' U(a') P(c | a', H)``,
  so at c = 1, ``p(a | c=1, H) ∝ PI(a | H)``.
* ``dense`` estimates the same target with a label for every candidate. The training
  function is known in full, so the return-to-go that each unevaluated candidate a
  *would* get if taken next, ``1[y(a) < min_j y_j]``, is known (``labels.improvement_targets``).
  A per-candidate Bernoulli likelihood (BCE on the c=1 logit) is minimised by
  ``σ(logit(a, H)) = P(y(a) < y* | H) = PI(a | H)``, and since queries are drawn uniformly
  among the unevaluated candidates (``U``), ``U(a) σ(logit) / Σ`` is the same
  ``p(a | c=1, H)``. No importance weight is needed because no action is preferred;
  the behaviour policy only shapes which histories are seen. When that policy depends
  on the history alone, P(f | H) is the GP posterior, so the labels are unbiased.

:func:`train` is a plain loop over named helpers: :mod:`.run` starts or resumes a run (model,
optimiser, schedule, trainer state) and writes its checkpoint, :mod:`.objective` holds the loss,
:mod:`.validation` the validation regret, :mod:`.progress` the bar and ``metrics.jsonl``, and
:mod:`.interrupts` the signal rules. The *first stage* is the model's cheap scorer (config key
``screen``); the *cascade* decides with it and the full model (see :mod:`icee_bo.decision`).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from contextlib import ExitStack, closing
from pathlib import Path

import torch

from icee_bo.checkpoints import load_model, save_model
from icee_bo.config import TrainConfig
from icee_bo.data import Batch, BatchSource, TaskSampler, prior_batches
from icee_bo.denormals import flush_denormals
from icee_bo.errors import InputError, TrainingError
from icee_bo.model import ICEEModel
from icee_bo.training.interrupts import CHECKPOINT_NEARLY_DONE, final_validation, sigint_deferred, sigterm_flag
from icee_bo.training.objective import batch_loss
from icee_bo.training.progress import Progress
from icee_bo.training.run import METRICS, RESUMABLE_CHANGES, TRAINER_STATE, Run, save_checkpoint, start_run
from icee_bo.training.validation import validation_auc

__all__ = ["batch_loss", "validation_auc", "train", "TrainingError", "TRAINER_STATE", "METRICS", "RESUMABLE_CHANGES"]


class _Objective(torch.nn.Module):
    """The loss as a module, so that DDP's hooks see the forward pass."""

    def __init__(self, model: ICEEModel, cfg: TrainConfig):
        super().__init__()
        self.model, self.cfg = model, cfg
        self._teacher = None  # not a submodule: never trained, saved or synchronised
        if cfg.teacher:
            teacher = load_model(cfg.teacher, device=next(model.parameters()).device).eval()
            self._teacher = teacher.requires_grad_(False)

    def forward(self, batch: Batch) -> torch.Tensor:
        return batch_loss(self.model, batch, self.cfg, denom=self.cfg.batch_size * self.cfg.prefixes,
                          teacher=self._teacher)


def train(cfg: TrainConfig, out: str | os.PathLike, resume: bool = False, device: str = "cpu",
          time_limit_s: float | None = None, progress: bool = True, source: BatchSource | None = None,
          val_sampler: TaskSampler | None = None, stop_after: int | None = None, bf16: bool = False) -> dict:
    """Train (or resume training) a model; checkpoints and metrics go to ``out``.

    Writes ``out/model.safetensors`` + ``config.json`` (latest), ``out/best/`` (best
    validation AUC), ``out/trainer_state.pt`` (optimiser state, read back with
    ``weights_only=True``), ``out/metrics.jsonl`` and ``out/train_config.toml``.
    Under ``torchrun`` each rank takes an equal share of every global batch and DDP
    averages the gradients; rank 0 writes the files.

    Args:
        cfg: the run.
        out: output folder.
        resume: continue from ``out``'s checkpoint with the same data stream.
        device: ``"cpu"`` or ``"cuda"`` (bf16 autocast on CUDA).
        time_limit_s: stop (with a checkpoint) after this many seconds (a positive number); the
            final validation comes after it.
        progress: show a progress bar.
        source: the training data, ``step -> Batch`` (default
            ``icee_bo.data.prior_batches(cfg)``, the GP prior ``cfg.prior``; a table prior is
            ``prior_batches(cfg, TablePrior(...))``, logs are ``logged_batches(logs, cfg)``).
        val_sampler: task sampler for validation (default the GP prior ``cfg.prior``).
        stop_after: stop (with a checkpoint) once this many steps are done, as an
            interruption would; the schedule still follows ``cfg.steps``.
        bf16: bf16 autocast of the training step on the CPU too (CUDA always has it): the linear
            layers in bf16, the attention's softmax and the losses in fp32.

    Ctrl-C (``KeyboardInterrupt``) and ``SIGTERM`` end the current step, write a checkpoint
    and a validation (so ``best/`` exists), and return; a time-limited run ends the same way.
    The checkpoint (weights, config and trainer state, one atomic commit) is written before
    that final validation, which is announced on stderr; a Ctrl-C while the checkpoint is
    written waits for it, and the final validation goes on after one more Ctrl-C (a second
    one skips it, leaving the checkpoint).

    Returns:
        Summary dict: steps done, last loss (of the last step trained, also when a finished run
        is resumed), best validation AUC (None on a process that ran no validation, e.g. DDP
        ranks other than 0), throughput, and ``interrupted`` (True when a signal ended the run).

    Raises:
        TrainingError: on a non-finite loss (the last good checkpoint stays in ``out``);
            ``resume=True`` on a folder without a trainer state, or whose config differs
            from ``cfg`` (the message lists the differing keys); ``resume=False`` on a folder
            that already holds a run (nothing is overwritten).
    """
    _check_time_limit(time_limit_s)
    out = Path(out)
    source = source if source is not None else prior_batches(cfg)
    run = start_run(cfg, out, resume, device, progress, _Objective)
    autocast = _autocast_factory(run.dev, bf16)
    interrupted, final_record = False, None
    with ExitStack() as stack, flush_denormals():
        stop_signal = stack.enter_context(sigterm_flag(run.rank == 0))
        log = stack.enter_context(closing(Progress(run, progress)))
        last_checkpoint = time.time()
        try:
            while run.step < cfg.steps:
                _train_step(run, source, log, autocast)
                record = log.step_record(run)
                if run.step == cfg.steps:
                    final_record, record = record, None  # logged with the final validation, after the checkpoint
                elif run.rank == 0 and run.step % cfg.val_every == 0:
                    record = _validate(run, val_sampler, record or {"step": run.step, "loss": run.loss})
                log.write(record)
                log.advance(record, run.loss)
                if time.time() - last_checkpoint > cfg.checkpoint_every_s:
                    save_checkpoint(run)
                    last_checkpoint = time.time()
                if stop_signal:
                    interrupted = True
                    break
                if (time_limit_s is not None and log.elapsed() > time_limit_s) or \
                        (stop_after is not None and run.step >= stop_after):
                    break
        except KeyboardInterrupt:
            interrupted = True  # the step in flight is dropped; everything before it is kept below
        interrupted = _finish(run, val_sampler, log, final_record) or interrupted
    return {"steps": run.step, "loss": run.loss, "best_val_auc": run.best_val if math.isfinite(run.best_val) else None,
            **log.throughput(), "interrupted": interrupted}


def _check_time_limit(time_limit_s) -> None:
    if time_limit_s is not None and (isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float))
                                     or not math.isfinite(time_limit_s) or time_limit_s <= 0):
        raise InputError(f"time_limit_s (--minutes) must be a positive number of seconds, got {time_limit_s!r}")


def _train_step(run: Run, source: BatchSource, log: Progress, autocast) -> None:
    """One optimiser step on this rank's share of global batch ``run.step``; ``run.step`` then counts it."""
    cfg, world = run.cfg, run.world
    ta = time.time()
    batch = source(run.step).rows(slice(run.rank * run.shard, (run.rank + 1) * run.shard)).to(run.dev)
    tb = time.time()
    with autocast():
        loss = run.net(batch)
    if world > 1:
        loss_all = loss.detach().clone()
        torch.distributed.all_reduce(loss_all)
        run.loss = float(loss_all)
    else:
        run.loss = float(loss.detach())
    if not math.isfinite(run.loss):
        raise TrainingError(f"Non-finite loss {run.loss} at step {run.step}; the last good checkpoint is kept in {run.out}")
    run.opt.zero_grad(set_to_none=True)
    (loss * world if world > 1 else loss).backward()  # DDP averages over ranks; undo to get the global sum
    torch.nn.utils.clip_grad_norm_(run.model.parameters(), cfg.grad_clip)
    run.opt.step()
    run.sched.step()
    run.step += 1  # from here on the model holds this step: a checkpoint says so
    log.count(tb - ta, time.time() - tb, cfg.batch_size * cfg.prefixes)


def cpu_has_native_bf16(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this CPU computes bf16 matmuls natively (AMX or AVX-512 BF16); True where it cannot be read."""
    try:
        flags = set(Path(cpuinfo).read_text().split())
    except OSError:
        return True  # not Linux: no grounds to warn
    return bool(flags & {"amx_bf16", "avx512_bf16"})


def _autocast_factory(dev: torch.device, bf16_cpu: bool):
    """A callable giving each step's autocast context; warns once where the CPU would emulate bf16."""
    if bf16_cpu and dev.type == "cpu" and not cpu_has_native_bf16():
        warnings.warn("bf16=True on a CPU without AMX or AVX-512 BF16 (no amx_bf16 / avx512_bf16 in /proc/cpuinfo): "
                      "torch emulates bf16 here, and training runs several times slower than in fp32", stacklevel=3)
    return lambda: _autocast(dev, bf16_cpu)


def _autocast(dev: torch.device, bf16_cpu: bool):
    """bf16 autocast on CUDA, and on the CPU when ``bf16_cpu``."""
    if dev.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_cpu)


def _validate(run: Run, val_sampler: TaskSampler | None, record: dict) -> dict:
    """``record`` with the validation AUC of every acquisition; a new best is saved in ``best/``.
    A first-stage-only run (``train_only = "screen"``) validates the cascade."""
    cfg, model = run.cfg, run.model
    short = cfg.val_shortlist if cfg.train_only == "screen" else None
    aucs = {a: validation_auc(model, cfg, sampler=val_sampler, acquisition=a, shortlist=short)
            for a in model.cfg.acquisitions}
    val = aucs[model.cfg.acquisition]
    run.last_val_step = run.step
    if val < run.best_val:
        run.best_val = val
        save_model(run.out / "best", model, {**run.extra, "step": run.step, "val_auc": val})
    return {**record, "val_auc": val, **{f"val_auc_{a}": v for a, v in aucs.items()}}


def _finish(run: Run, val_sampler: TaskSampler | None, log: Progress, final_record: dict | None) -> bool:
    """The end of a run: the checkpoint, then (rank 0, if steps were trained since the last one)
    the announced final validation, and its record. True when a second Ctrl-C skipped it."""
    with sigint_deferred(CHECKPOINT_NEARLY_DONE):
        save_checkpoint(run)
    skipped = False
    if run.rank == 0 and run.step > run.start and run.last_val_step != run.step:
        best_before = run.best_val
        cfg = run.cfg
        announcement = (f"icee-bo: checkpoint saved at step {run.step} in {run.out}; final validation on "
                        f"{cfg.val_tasks} tasks (budget {cfg.val_budget}) so that best/ is up to date")
        final_record = final_validation(lambda r: _validate(run, val_sampler, r),
                                        final_record or {"step": run.step, "loss": run.loss}, announcement, log.announce)
        if run.best_val != best_before:
            with sigint_deferred(CHECKPOINT_NEARLY_DONE):
                save_checkpoint(run)  # the trainer state's best_val, so that a resumed run keeps best/
        skipped = final_record.get("val_auc") is None
    if run.rank == 0 and final_record is not None:
        log.write(final_record)
    return skipped
