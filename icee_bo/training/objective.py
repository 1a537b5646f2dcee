"""The training objectives (see :mod:`icee_bo.training`): the loss of one batch.

Terms: the *first stage* is the model's cheap scorer (config key ``screen``, weights
``screen.*``); ``train_only = "screen"`` trains it alone, on the labels or distilled from the
full model. ``train_only = "candidates"`` trains the candidate path alone, on the labels or distilled
from a teacher model (``TrainConfig.teacher``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from icee_bo import bar_distribution as bars
from icee_bo.config import TrainConfig
from icee_bo.data import Batch
from icee_bo.model import ICEEModel

__all__ = ["batch_loss"]

LOG_EI_FLOOR = 12.0  # nats below a sequence's best log EI: the order of hopeless candidates does not matter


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
            log_t = torch.maximum(log_t, top - LOG_EI_FLOOR)
            log_err = F.smooth_l1_loss(logits[..., 1], log_t, reduction="none", beta=1.0)
            err = torch.where(batch.exact.unsqueeze(1), log_err, err)
        loss = loss + cfg.ei_weight * (err * batch.q_valid).sum() / (denom * Q)
    if logits.shape[-1] > 2:  # the full model's predictive bar distribution: its log-likelihood
        target = bars.bin_probabilities(batch.pred_mean, batch.pred_std, model.bar_borders)
        ce = bars.cross_entropy(logits[..., 2:], target)
        loss = loss + cfg.pred_weight * (ce * batch.q_valid).sum() / (denom * Q)
    return loss


def _distillation_loss(first: torch.Tensor, teacher: torch.Tensor, batch: Batch, denom: int,
                       floor: float | None = None, top_weight: float = 0.0, rank_by: int = 1) -> torch.Tensor:
    """A student's outputs (the first stage's, or a candidate path's) against a teacher's (the full model's):
    squared error of the c=1 logit, Huber of the second; ``floor``: the teacher's second output (log EI) raised
    to at most that many nats below each sequence's largest; ``top_weight`` (lambda): each query's error weighted by
    ``(1 + lambda Q p) / (1 + lambda)``, ``p`` the softmax of the teacher's output ``rank_by`` over the valid queries."""
    Q = teacher.shape[1]
    weight = batch.q_valid.float()
    if top_weight:
        p = torch.softmax(teacher[..., rank_by].masked_fill(~batch.q_valid, -math.inf), dim=1)
        p = torch.where(batch.q_valid, p, 0.0)  # a row without a valid query would be NaN
        weight = weight * (1 + top_weight * batch.q_valid.sum(1, keepdim=True) * p) / (1 + top_weight)
    if floor is not None:
        second = teacher[..., 1]
        top = torch.where(batch.q_valid, second, -math.inf).amax(1, keepdim=True)
        teacher = torch.stack([teacher[..., 0], torch.maximum(second, top - floor)], -1)
    err = (first[..., 0] - teacher[..., 0]).square() + F.smooth_l1_loss(first[..., 1], teacher[..., 1],
                                                                         reduction="none", beta=1.0)
    return (err * weight).sum() / (denom * Q)


def _sparse_loss(logits: torch.Tensor, batch: Batch, denom: int) -> torch.Tensor:
    """The paper's objective: ``-w log p(a | c, H)``, ``logits[..., 0]`` for c=1, ``logits[..., 1]`` for c=0."""
    lg = torch.where(batch.c.view(-1, 1) == 1, logits[..., 0], logits[..., 1]).masked_fill(~batch.q_valid, -math.inf)
    nll = -torch.log_softmax(lg, dim=-1).gather(1, batch.action.view(-1, 1)).squeeze(1)
    return (batch.weight * nll).sum() / denom


def batch_loss(model: ICEEModel, batch: Batch, cfg: TrainConfig, denom: int,
               teacher: ICEEModel | None = None) -> torch.Tensor:
    """Sum of the objective over ``batch``'s rows divided by ``denom`` rows.

    Dividing by the global number of rows (rather than this shard's) makes the average of
    data-parallel shards' gradients equal to the single-process gradient. A model with a
    first stage (``cfg.model.screen``) adds the same objective of its outputs, computed on a
    detached history encoding and candidate embedding, so the full model's gradient is
    unchanged by it. ``teacher`` (``cfg.teacher`` loaded): the candidate path learns its outputs.
    """
    if cfg.train_only == "screen":  # the rest is frozen: its forward pass needs no graph
        out = model(batch, full=cfg.screen_target == "distill", first_stage=True, frozen=True)
        if out.full is None:
            return _dense_loss(model, out.first_stage, batch, cfg, denom)
        return _distillation_loss(out.first_stage, out.full, batch, denom)
    if teacher is not None:
        with torch.no_grad():
            target = teacher(batch, first_stage=False).full
        log_ei = model.cfg.ei_head and model.cfg.ei_output == "log"
        return _distillation_loss(model(batch, first_stage=False).full[..., :2], target[..., :2], batch, denom,
                                  floor=LOG_EI_FLOOR if log_ei else None, top_weight=cfg.teacher_top_weight,
                                  rank_by=1 if model.cfg.ei_head else 0)
    if cfg.objective == "dense":
        out = model(batch)
        loss = _dense_loss(model, out.full, batch, cfg, denom)
        if out.first_stage is not None:
            loss = loss + _dense_loss(model, out.first_stage, batch, cfg, denom)
        return loss
    return _sparse_loss(model(batch, first_stage=False).full, batch, denom)
