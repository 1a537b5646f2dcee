"""Validation during training: the regret of greedy decisions on a fixed set of tasks."""

from __future__ import annotations

import dataclasses

import torch

from icee_bo.config import TrainConfig
from icee_bo.data import TaskSampler
from icee_bo.decision import CandidateScorer, choose
from icee_bo.model import ICEEModel
from icee_bo.priors import GPPrior, TaskBatch

__all__ = ["validation_auc"]

VALIDATION_SEED_OFFSET = 987_654_321  # the validation stream: one no training step uses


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
        gen = torch.Generator().manual_seed(cfg.seed + VALIDATION_SEED_OFFSET)
        tasks = _validation_tasks(cfg, sampler, gen)
        scorer = CandidateScorer(model, tasks.x, d=tasks.d, acquisition=acquisition, cat=tasks.cat,
                                 shortlist=shortlist)
        index = _rollout(scorer, tasks, min(cfg.val_budget, tasks.x.shape[1]), mode, gen)
        return _mean_regret(tasks, index)
    finally:
        model.train(was_training)


def _validation_tasks(cfg: TrainConfig, sampler: TaskSampler | None, gen: torch.Generator) -> TaskBatch:
    """The validation tasks: ``sampler``'s, or the GP prior's with an equal share per dimension."""
    if sampler is not None:
        return sampler(cfg.val_tasks, cfg.val_n, gen)
    p = cfg.prior
    parts = []
    dims = list(range(p.d_min, p.d_max + 1))
    for k, d in enumerate(dims):
        count = cfg.val_tasks // len(dims) + (k < cfg.val_tasks % len(dims))
        if count:
            parts.append(GPPrior(dataclasses.replace(p, d_min=d, d_max=d))(count, cfg.val_n, gen))
    return TaskBatch.concat(parts)


def _rollout(scorer: CandidateScorer, tasks: TaskBatch, budget: int, mode: str, gen: torch.Generator) -> torch.Tensor:
    """``(B, budget)`` indices chosen one by one from a random first point."""
    B, n = tasks.x.shape[:2]
    first = torch.randint(0, n, (B, 1), generator=gen)
    index = first
    excluded = torch.zeros(B, n, dtype=torch.bool).scatter_(1, first, True)
    for _ in range(budget - 1):
        s = scorer.log_scores(index, tasks.y.gather(1, index))
        a = choose(s, excluded, mode, gen)
        excluded.scatter_(1, a, True)
        index = torch.cat([index, a], 1)
    return index


def _mean_regret(tasks: TaskBatch, index: torch.Tensor) -> float:
    """Normalised simple regret of the best point so far, averaged over budgets 5.. and tasks."""
    f = tasks.f.double()
    best = torch.cummin(f.gather(1, index), 1).values  # (B, budget)
    lo, hi = f.min(1, keepdim=True).values, f.max(1, keepdim=True).values
    regret = (best - lo) / (hi - lo).clamp_min(1e-12)
    return float(regret[:, min(4, index.shape[1] - 1):].mean())
