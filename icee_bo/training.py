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
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F

from icee_bo.checkpoints import checkpoint_file, load_model, save_model
from icee_bo.config import TrainConfig, config_to_dict, dump_config
from icee_bo.data import Batch, BatchSource, TaskSampler, prior_batches
from icee_bo.decision import CandidateScorer, choose
from icee_bo.errors import InputError, TrainingError
from icee_bo.model import ICEEModel
from icee_bo.warm_start import warm_start
from icee_bo.priors import GPPrior, TaskBatch

__all__ = ["batch_loss", "validation_auc", "train", "TrainingError"]

TRAINER_STATE = "trainer_state.pt"
RESUMABLE_CHANGES = ("steps", "val_every", "checkpoint_every_s")  # keys --resume may change (with a warning)
METRICS = "metrics.jsonl"


def _dense_loss(model: ICEEModel, logits: torch.Tensor, batch: Batch, cfg: TrainConfig, denom: int) -> torch.Tensor:
    """The dense objective of outputs ``logits`` ``(S, Q, 2)`` (the full model's or the first stage's)."""
    Q = batch.target.shape[1]
    bce = F.binary_cross_entropy_with_logits(logits[..., 0], batch.target, reduction="none")
    loss = (bce * batch.q_valid).sum() / (denom * Q)
    if model.cfg.ei_head:  # weighted squared error of the EI estimate (module docstring of icee_bo.data)
        err = (model.expected_improvement(logits) - batch.improvement).square() * batch.imp_weight.unsqueeze(1)
        if model.cfg.ei_output == "log":
            # exact EI targets: Huber error of log EI (quadratic within 1 nat, linear beyond), the
            # target clamped 12 nats below the sequence's best (the order of hopeless candidates
            # does not matter); sampled targets stay in EI units
            log_t = torch.log(batch.improvement.clamp_min(1e-30))
            top = torch.where(batch.q_valid, log_t, -math.inf).amax(1, keepdim=True)
            log_t = torch.maximum(log_t, top - 12.0)
            log_err = F.smooth_l1_loss(logits[..., 1], log_t, reduction="none", beta=1.0)
            err = torch.where(batch.exact.unsqueeze(1), log_err, err)
        loss = loss + cfg.ei_weight * (err * batch.q_valid).sum() / (denom * Q)
    return loss


def batch_loss(model: ICEEModel, batch: Batch, cfg: TrainConfig, denom: int) -> torch.Tensor:
    """Sum of the objective over ``batch``'s rows divided by ``denom`` rows.

    Dividing by the global number of rows (rather than this shard's) makes the average of
    data-parallel shards' gradients equal to the single-process gradient. A model with a
    first-stage scorer (``cfg.model.screen``) adds the same objective of its outputs, computed
    on a detached history encoding and candidate embedding, so the full model's gradient is
    unchanged by it.
    """
    if cfg.train_only == "screen":  # the rest is frozen: its forward pass needs no graph
        with torch.no_grad():
            memory, key_mask = model.encode_history(batch.xh, batch.yh, batch.valid, batch.d, batch.cat)
            q = model.embed_candidates(batch.xq, batch.d, batch.cat)
            teacher = model.score(q, batch.xq, memory, key_mask, batch.xh, batch.d, batch.cat) \
                if cfg.screen_target == "distill" else None
        cache = model.screen_features(q, batch.xq, batch.d, batch.cat)
        first = model.score_screen(cache, batch.xq, memory, key_mask, batch.xh, batch.d, batch.cat, batch.yh, batch.valid)
        if teacher is None:
            return _dense_loss(model, first, batch, cfg, denom)
        Q = teacher.shape[1]
        err = (first[..., 0] - teacher[..., 0]).square() + F.smooth_l1_loss(first[..., 1], teacher[..., 1],
                                                                             reduction="none", beta=1.0)
        return (err * batch.q_valid).sum() / (denom * Q)
    memory, key_mask = model.encode_history(batch.xh, batch.yh, batch.valid, batch.d, batch.cat)
    q = model.embed_candidates(batch.xq, batch.d, batch.cat)
    logits = model.score(q, batch.xq, memory, key_mask, batch.xh, batch.d, batch.cat)  # (S, Q, 2)
    if cfg.objective == "dense":
        loss = _dense_loss(model, logits, batch, cfg, denom)
        if model.screen is not None:
            cache = model.screen_features(q.detach(), batch.xq, batch.d, batch.cat)
            first = model.score_screen(cache, batch.xq, memory.detach(), key_mask, batch.xh, batch.d, batch.cat,
                                       batch.yh, batch.valid)
            loss = loss + _dense_loss(model, first, batch, cfg, denom)
        return loss
    # sparse: logits[..., 0] for c=1, logits[..., 1] for c=0
    lg = torch.where(batch.c.view(-1, 1) == 1, logits[..., 0], logits[..., 1]).masked_fill(~batch.q_valid, -math.inf)
    nll = -torch.log_softmax(lg, dim=-1).gather(1, batch.action.view(-1, 1)).squeeze(1)
    return (batch.weight * nll).sum() / denom


def validation_auc(model: ICEEModel, cfg: TrainConfig, sampler: TaskSampler | None = None,
                   acquisition: str = "pi", mode: str = "greedy", shortlist: int | None = None) -> float:
    """Mean normalised regret over budgets 5..``cfg.val_budget`` (area under the regret curve).

    ``shortlist``: decide through the cascade with this shortlist (None: the full model everywhere).

    A fixed set of ``cfg.val_tasks`` tasks with ``cfg.val_n`` candidates each, from a stream no
    training step uses (from ``sampler`` if given, else the GP prior ``cfg.prior``); the
    dimension cycles through ``prior.d_min..d_max`` for GP tasks. Every task starts from one
    random point. The model is left in the mode (train or eval) it was found in.
    """
    was_training = model.training
    try:
        return _validation_auc(model, cfg, sampler, acquisition, mode, shortlist)
    finally:
        model.train(was_training)


def _validation_auc(model: ICEEModel, cfg: TrainConfig, sampler: TaskSampler | None, acquisition: str, mode: str,
                    shortlist: int | None) -> float:
    gen = torch.Generator().manual_seed(cfg.seed + 987_654_321)
    if sampler is None:
        p = cfg.prior
        parts = []
        dims = list(range(p.d_min, p.d_max + 1))
        for k, d in enumerate(dims):  # an equal share of tasks per dimension
            count = cfg.val_tasks // len(dims) + (k < cfg.val_tasks % len(dims))
            if count:
                parts.append(GPPrior(dataclasses.replace(p, d_min=d, d_max=d))(count, cfg.val_n, gen))
        tasks = TaskBatch.concat(parts)
    else:
        tasks = sampler(cfg.val_tasks, cfg.val_n, gen)
    n = tasks.x.shape[1]
    B = tasks.x.shape[0]
    scorer = CandidateScorer(model, tasks.x, d=tasks.d, acquisition=acquisition, cat=tasks.cat, shortlist=shortlist)
    first = torch.randint(0, n, (B, 1), generator=gen)
    index = first
    excluded = torch.zeros(B, n, dtype=torch.bool).scatter_(1, first, True)
    budget = min(cfg.val_budget, n)
    for _ in range(budget - 1):
        s = scorer.log_scores(index, tasks.y.gather(1, index))
        a = choose(s, excluded, mode, gen)
        excluded.scatter_(1, a, True)
        index = torch.cat([index, a], 1)
    f = tasks.f.double()
    best = torch.cummin(f.gather(1, index), 1).values  # (B, budget)
    lo, hi = f.min(1, keepdim=True).values, f.max(1, keepdim=True).values
    regret = (best - lo) / (hi - lo).clamp_min(1e-12)
    return float(regret[:, min(4, budget - 1):].mean())


class _Objective(torch.nn.Module):
    """The loss as a module, so that DDP's hooks see the forward pass."""

    def __init__(self, model: ICEEModel, cfg: TrainConfig):
        super().__init__()
        self.model, self.cfg = model, cfg

    def forward(self, batch: Batch) -> torch.Tensor:
        return batch_loss(self.model, batch, self.cfg, denom=self.cfg.batch_size * self.cfg.prefixes)


def _lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    def f(step: int) -> float:
        if step < cfg.warmup:
            return (step + 1) / cfg.warmup
        p = min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))
        return cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p))
    return f


def _dist():
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


def train(
    cfg: TrainConfig,
    out: str | os.PathLike,
    resume: bool = False,
    device: str = "cpu",
    time_limit_s: float | None = None,
    progress: bool = True,
    source: BatchSource | None = None,
    val_sampler: TaskSampler | None = None,
    stop_after: int | None = None,
) -> dict:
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
    if time_limit_s is not None and (isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float))
                                     or not math.isfinite(time_limit_s) or time_limit_s <= 0):
        raise InputError(f"time_limit_s (--minutes) must be a positive number of seconds, got {time_limit_s!r}")
    out = Path(out)
    source = source if source is not None else prior_batches(cfg)
    rank, world = _dist()
    if cfg.batch_size % world:
        raise InputError(f"batch_size={cfg.batch_size} must be divisible by the world size {world}")
    dev = _device(device)
    start = 0
    last_loss = math.nan
    if resume:
        if not checkpoint_file(out, TRAINER_STATE).is_file():
            raise TrainingError(f"--resume: {out} has no {TRAINER_STATE}, so there is no run to resume "
                                "(nothing was changed there)")
        _check_same_config(out, cfg)
        model = load_model(out, device=dev).train()
        state = torch.load(checkpoint_file(out, TRAINER_STATE), weights_only=True, map_location=dev)
        start = int(state["step"])
        last_loss = _truncate_metrics(out / METRICS, start)
        last_loss = float(state.get("loss", last_loss))  # older trainer states have no loss
    else:
        if checkpoint_file(out, TRAINER_STATE).is_file() or checkpoint_file(out, "model.safetensors").is_file():
            raise TrainingError(f"{out} already holds a model; pass resume=True (--resume) to continue it, "
                                "or choose another folder")
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            model = ICEEModel(cfg.model)
        if cfg.init_from:
            fresh = warm_start(model, load_model(cfg.init_from))
            if rank == 0 and progress:
                print(f"warm start from {cfg.init_from}; fresh tensors: {fresh}")
        model = model.to(dev).train()
        state = None
    net = _Objective(model, cfg)
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(net, device_ids=[dev.index] if dev.type == "cuda" else None)
    for n_, p in model.named_parameters():  # train_only: the rest stays frozen
        p.requires_grad_(not cfg.train_only or n_.startswith(cfg.train_only + "."))
    trained = [(n_, p) for n_, p in model.named_parameters() if p.requires_grad]
    decay = [p for n_, p in trained if p.ndim >= 2]
    no_decay = [p for n_, p in trained if p.ndim < 2]
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=cfg.lr
    )
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(cfg))
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        best_val = float(state["best_val"])
    else:
        best_val = math.inf
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_config.toml").write_text(dump_config(cfg))
    extra = {"train_config": config_to_dict(cfg)}

    def checkpoint(step: int) -> None:
        """Weights, config and trainer state as one commit (see :mod:`icee_bo.checkpoints`)."""
        if rank != 0:
            return
        trainer = {"step": step, "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "best_val": best_val,
                   "loss": loss_val}
        save_model(out, model, {**extra, "step": step}, files={TRAINER_STATE: lambda p: torch.save(trainer, p)})

    stop_signal: list[str] = []
    previous = None
    if rank == 0 and threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, lambda *_: stop_signal.append("SIGTERM"))
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, dynamic_ncols=True)
    metrics = open(out / METRICS, "a") if rank == 0 else None
    t0 = last_ckpt = time.time()
    data_time = model_time = 0.0
    seqs = 0
    loss_val = last_loss
    shard = cfg.batch_size * cfg.prefixes // world
    step = start
    last_val_step = -1
    autocast = torch.autocast("cuda", dtype=torch.bfloat16) if dev.type == "cuda" else torch.autocast("cpu", enabled=False)
    def validate(done: int, record: dict | None) -> dict:
        nonlocal best_val, last_val_step
        short = cfg.val_shortlist if cfg.train_only == "screen" else None
        aucs = {a: validation_auc(model, cfg, sampler=val_sampler, acquisition=a, shortlist=short)
                for a in model.cfg.acquisitions}
        val = aucs[model.cfg.acquisition]
        last_val_step = done
        if val < best_val:
            best_val = val
            save_model(out / "best", model, {**extra, "step": done, "val_auc": val})
        return {**record, "val_auc": val, **{f"val_auc_{a}": v for a, v in aucs.items()}}

    interrupted = False
    final_record = None
    try:
        while step < cfg.steps:
            ta = time.time()
            full = source(step)
            batch = full.rows(slice(rank * shard, (rank + 1) * shard)).to(dev)
            tb = time.time()
            with autocast:
                loss = net(batch)
            if world > 1:
                loss_all = loss.detach().clone()
                torch.distributed.all_reduce(loss_all)
                loss_val = float(loss_all)
            else:
                loss_val = float(loss.detach())
            if not math.isfinite(loss_val):
                raise TrainingError(f"Non-finite loss {loss_val} at step {step}; the last good checkpoint is kept in {out}")
            opt.zero_grad(set_to_none=True)
            (loss * world if world > 1 else loss).backward()  # DDP averages over ranks; undo to get the global sum
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            sched.step()
            step = done = step + 1  # from here on the model holds this step: a checkpoint says so
            tc = time.time()
            data_time += tb - ta
            model_time += tc - tb
            seqs += cfg.batch_size * cfg.prefixes
            record = None
            if done % 25 == 0 or done == cfg.steps:
                el = max(1e-9, data_time + model_time)
                record = {"step": done, "loss": loss_val, "lr": sched.get_last_lr()[0], "seq_per_s": seqs / el,
                          "data_share": data_time / el, "elapsed_s": time.time() - t0}
            if done == cfg.steps:
                final_record = record  # logged with the final validation, after the checkpoint
                record = None
            elif rank == 0 and done % cfg.val_every == 0:
                record = validate(done, record or {"step": done, "loss": loss_val})
            if rank == 0 and record is not None:
                metrics.write(json.dumps(record) + "\n")
                metrics.flush()
            if bar is not None:
                bar.update(1)
                if record is not None:
                    bar.set_postfix(loss=f"{loss_val:.4f}", seq_s=f"{record.get('seq_per_s', 0):.0f}",
                                    val=f"{record.get('val_auc', math.nan):.4f}")
            if time.time() - last_ckpt > cfg.checkpoint_every_s:
                checkpoint(done)
                last_ckpt = time.time()
            if stop_signal:
                interrupted = True
                break
            if time_limit_s is not None and time.time() - t0 > time_limit_s:
                break
            if stop_after is not None and done >= stop_after:
                break
    except KeyboardInterrupt:
        interrupted = True  # the step in flight is dropped; everything before it is kept below
    try:
        with _sigint_deferred("icee-bo: writing the checkpoint; it is nearly done"):
            checkpoint(step)
        if rank == 0 and step > start and last_val_step != step:
            best_before = best_val
            final_record = _final_validation(validate, step, final_record or {"step": step, "loss": loss_val},
                                             cfg, out, bar)
            if best_val != best_before:
                with _sigint_deferred("icee-bo: writing the checkpoint; it is nearly done"):
                    checkpoint(step)  # the trainer state's best_val, so that a resumed run keeps best/
            interrupted = interrupted or final_record.get("val_auc") is None
        if rank == 0 and final_record is not None:
            metrics.write(json.dumps(final_record) + "\n")
    finally:
        if bar is not None:
            bar.close()
        if metrics is not None:
            metrics.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    el = max(1e-9, data_time + model_time)
    return {"steps": step, "loss": loss_val, "best_val_auc": best_val if math.isfinite(best_val) else None,
            "seq_per_s": seqs / el, "data_share": data_time / el, "interrupted": interrupted}


@contextmanager
def _sigint_deferred(message: str, give_way_after: int | None = None):
    """Hold Ctrl-C (SIGINT) back while the block runs: each one prints ``message``; the
    ``give_way_after``-th raises ``KeyboardInterrupt`` as usual (None: never). Outside the main
    thread signals cannot be handled, so the block just runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    count = 0

    def handler(*_):
        nonlocal count
        count += 1
        if give_way_after is not None and count >= give_way_after:
            raise KeyboardInterrupt
        print(message, file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _final_validation(validate, step: int, record: dict, cfg: TrainConfig, out: Path, bar) -> dict:
    """The announced last validation (so that ``best/`` exists); a second Ctrl-C skips it."""
    msg = (f"icee-bo: checkpoint saved at step {step} in {out}; final validation on {cfg.val_tasks} tasks "
           f"(budget {cfg.val_budget}) so that best/ is up to date")
    if bar is not None:
        bar.write(msg, file=sys.stderr)
    else:
        print(msg, file=sys.stderr, flush=True)
    try:
        with _sigint_deferred("icee-bo: the final validation goes on (the checkpoint is saved); "
                              "press Ctrl-C again to skip it", give_way_after=2):
            return validate(step, record)
    except KeyboardInterrupt:
        print("icee-bo: final validation skipped; the checkpoint is saved", file=sys.stderr, flush=True)
        return record


def _device(device: str) -> torch.device:
    """The torch device, with a one-line error where it is not available."""
    try:
        dev = torch.device(device)
    except RuntimeError as e:
        raise InputError(f"Unknown device {device!r}: {e}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device {device!r} asked for, but this torch build has no usable CUDA "
                         f"(torch {torch.__version__}, cuda available: False)")
    return dev


def _check_same_config(out: Path, cfg: TrainConfig) -> None:
    """Refuse to resume a run whose saved config differs from ``cfg``, naming the keys."""
    from icee_bo.config import config_from_dict

    path = out / "train_config.toml"
    if not path.is_file():
        raise TrainingError(f"--resume: {path} is missing, so the run's config cannot be checked")
    import tomllib

    saved = config_to_dict(config_from_dict(TrainConfig, tomllib.loads(path.read_text())))
    now = config_to_dict(cfg)

    def diff(a, b, prefix=""):
        out_ = []
        for k in sorted(set(a) | set(b)):
            if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
                out_ += diff(a[k], b[k], prefix + k + ".")
            elif a.get(k) != b.get(k):
                out_.append(f"{prefix}{k}: {a.get(k)!r} -> {b.get(k)!r}")
        return out_
    changed = diff(saved, now)
    # the data stream and model do not depend on these; a longer run (steps) reshapes the lr schedule
    soft = [c for c in changed if c.split(":")[0] in RESUMABLE_CHANGES]
    hard = [c for c in changed if c not in soft]
    if hard:
        raise TrainingError("--resume with a changed config would not continue the same run; differences: "
                            + "; ".join(changed))
    if soft:
        warnings.warn("--resume with changed settings: " + "; ".join(soft), RuntimeWarning, stacklevel=3)


def _truncate_metrics(path: Path, step: int) -> float:
    """Drop metric records after ``step`` (written after the last checkpoint), so a resumed
    run does not log those steps twice; returns the last kept loss (NaN if none)."""
    if not path.is_file():
        return math.nan
    keep = []
    loss = math.nan
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
            if rec.get("step", 0) <= step:
                keep.append(line)
                loss = float(rec.get("loss", loss))
        except (json.JSONDecodeError, AttributeError, TypeError, ValueError):
            continue  # a torn last line
    path.write_text("".join(k + "\n" for k in keep))
    return loss
