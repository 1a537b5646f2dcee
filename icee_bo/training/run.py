"""The state of one training run: how it starts (fresh or resumed), its optimiser and schedule,
and its checkpoint (weights, config and trainer state, one commit; see :mod:`icee_bo.checkpoints`)."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import warnings
from pathlib import Path
from typing import Callable

import torch

from icee_bo.checkpoints import checkpoint_file, load_model, save_model
from icee_bo.config import TRAINED_PARTS, TrainConfig, config_from_dict, config_to_dict, dump_config
from icee_bo.errors import InputError, TrainingError
from icee_bo.model import ICEEModel
from icee_bo.warm_start import warm_start

__all__ = ["TRAINER_STATE", "METRICS", "RESUMABLE_CHANGES", "Run", "start_run", "save_checkpoint", "device"]

TRAINER_STATE = "trainer_state.pt"
RESUMABLE_CHANGES = ("steps", "val_every", "checkpoint_every_s")  # keys --resume may change (with a warning)
METRICS = "metrics.jsonl"


@dataclasses.dataclass
class Run:
    """What the loop carries from step to step. Rank 0 writes the files."""

    cfg: TrainConfig
    out: Path
    rank: int
    world: int
    dev: torch.device
    model: ICEEModel
    net: torch.nn.Module  # the loss as a module (DDP-wrapped on several ranks)
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LambdaLR
    start: int  # the step the run (re)started from
    step: int  # steps done; the model holds this step
    loss: float  # of the last step trained
    best_val: float = math.inf
    last_val_step: int = -1
    extra: dict = dataclasses.field(default_factory=dict)  # saved with every checkpoint

    @property
    def shard(self) -> int:
        """Rows of each global batch on this rank."""
        return self.cfg.batch_size * self.cfg.prefixes // self.world


def start_run(cfg: TrainConfig, out: Path, resume: bool, device_name: str, progress: bool,
              objective: Callable[[ICEEModel, TrainConfig], torch.nn.Module]) -> Run:
    """A fresh run in ``out`` (refused where a model is), or the one there resumed; writes
    ``out/train_config.toml`` (rank 0). ``objective(model, cfg)`` is the loss as a module, wrapped
    in DDP under ``torchrun``."""
    rank, world = _dist()
    if cfg.batch_size % world:
        raise InputError(f"batch_size={cfg.batch_size} must be divisible by the world size {world}")
    dev = device(device_name)
    if resume:
        model, state, start, last_loss = _resumed(cfg, out, dev)
    else:
        model, state, start, last_loss = _fresh(cfg, out, dev, rank == 0 and progress), None, 0, math.nan
    net = objective(model, cfg)
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(net, device_ids=[dev.index] if dev.type == "cuda" else None)
    return _finish_start(cfg, out, rank, world, dev, model, net, state, start, last_loss)


def _finish_start(cfg, out, rank, world, dev, model, net, state, start, last_loss) -> Run:
    """The optimiser and schedule (restored from ``state`` where resumed) and the run's config file."""
    opt, sched = _optimiser(model, cfg)
    run = Run(cfg, out, rank, world, dev, model, net, opt, sched, start, start, last_loss,
              extra={"train_config": config_to_dict(cfg)})
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        run.best_val = float(state["best_val"])
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_config.toml").write_text(dump_config(cfg))
    return run


def _resumed(cfg: TrainConfig, out: Path, dev: torch.device) -> tuple:
    """The model, trainer state, step and last loss of the run in ``out``."""
    if not checkpoint_file(out, TRAINER_STATE).is_file():
        raise TrainingError(f"--resume: {out} has no {TRAINER_STATE}, so there is no run to resume "
                            "(nothing was changed there)")
    _check_same_config(out, cfg)
    model = load_model(out, device=dev).train()
    state = torch.load(checkpoint_file(out, TRAINER_STATE), weights_only=True, map_location=dev)
    start = int(state["step"])
    last_loss = _truncate_metrics(out / METRICS, start)
    last_loss = float(state.get("loss", last_loss))  # older trainer states have no loss
    return model, state, start, last_loss


def _fresh(cfg: TrainConfig, out: Path, dev: torch.device, verbose: bool) -> ICEEModel:
    """A new model from ``cfg.seed`` (the global random state untouched), warm-started from ``cfg.init_from``."""
    if checkpoint_file(out, TRAINER_STATE).is_file() or checkpoint_file(out, "model.safetensors").is_file():
        raise TrainingError(f"{out} already holds a model; pass resume=True (--resume) to continue it, "
                            "or choose another folder")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model = ICEEModel(cfg.model)
    if cfg.init_from:
        fresh = warm_start(model, load_model(cfg.init_from))
        if verbose:
            print(f"warm start from {cfg.init_from}; fresh tensors: {fresh}")
    return model.to(dev).train()


def _optimiser(model: ICEEModel, cfg: TrainConfig):
    """AdamW over the trained parameters (``cfg.train_only``: the rest frozen; no weight decay on
    vectors) and the warmup + cosine schedule."""
    for n_, p in model.named_parameters():
        p.requires_grad_(not cfg.train_only or n_.startswith(TRAINED_PARTS[cfg.train_only]))
    trained = [(n_, p) for n_, p in model.named_parameters() if p.requires_grad]
    decay = [p for n_, p in trained if p.ndim >= 2]
    no_decay = [p for n_, p in trained if p.ndim < 2]
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=cfg.lr
    )
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(cfg))


def save_checkpoint(run: Run) -> None:
    """Weights, config and trainer state as one commit (rank 0; the others return)."""
    if run.rank != 0:
        return
    trainer = {"step": run.step, "optimizer": run.opt.state_dict(), "scheduler": run.sched.state_dict(),
               "best_val": run.best_val, "loss": run.loss}
    save_model(run.out, run.model, {**run.extra, "step": run.step},
               files={TRAINER_STATE: lambda p: torch.save(trainer, p)})


def _lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    def f(step: int) -> float:
        if step < cfg.warmup:
            return (step + 1) / cfg.warmup
        p = min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))
        return cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p))
    return f


def _dist() -> tuple[int, int]:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


def device(device: str) -> torch.device:
    """The torch device, with a one-line error where it is not available."""
    try:
        dev = torch.device(device)
    except RuntimeError as e:
        raise InputError(f"Unknown device {device!r}: {e}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device {device!r} asked for, but this torch build has no usable CUDA "
                         f"(torch {torch.__version__}, cuda available: False)")
    return dev


def _config_diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    """``"key: old -> new"`` for every key (dotted into sections) whose value differs."""
    out = []
    for k in sorted(set(a) | set(b)):
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            out += _config_diff(a[k], b[k], prefix + k + ".")
        elif a.get(k) != b.get(k):
            out.append(f"{prefix}{k}: {a.get(k)!r} -> {b.get(k)!r}")
    return out


def _check_same_config(out: Path, cfg: TrainConfig) -> None:
    """Refuse to resume a run whose saved config differs from ``cfg``, naming the keys."""
    path = out / "train_config.toml"
    if not path.is_file():
        raise TrainingError(f"--resume: {path} is missing, so the run's config cannot be checked")
    saved = config_to_dict(config_from_dict(TrainConfig, tomllib.loads(path.read_text())))
    changed = _config_diff(saved, config_to_dict(cfg))
    # the data stream and model do not depend on these; a longer run (steps) reshapes the lr schedule
    soft = [c for c in changed if c.split(":")[0] in RESUMABLE_CHANGES]
    hard = [c for c in changed if c not in soft]
    if hard:
        raise TrainingError("--resume with a changed config would not continue the same run; differences: "
                            + "; ".join(changed))
    if soft:
        warnings.warn("--resume with changed settings: " + "; ".join(soft), RuntimeWarning, stacklevel=5)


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
