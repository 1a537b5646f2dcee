"""Per-dimension relevance scales of the candidate path's distance bias, read from the history.

A GP fits a lengthscale per input dimension. The distance bias of :class:`icee_bo.attention.DistanceAttention` is
isotropic, so without these scales the model cannot tell a column that matters from one that does not. A model with
``cfg.relevance`` multiplies every position of its candidate path by a factor per dimension (a squared distance
then weighs dimension ``j`` by ``scale_j^2``). It reads the factors either from its encoding of the history
(``relevance_input = "null"``: the null token's state) or from :func:`dimension_statistics`
(``"statistics"``) through :class:`StatisticsRelevance`, one small MLP shared by every dimension.
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["RELEVANCE_LOG_BOUND", "N_DIMENSION_STATISTICS", "bounded_scales", "dimension_statistics",
           "StatisticsRelevance"]

# a relevance scale lies in [e^-3, e^3]: a dimension's squared distances weigh from 1/400 to 400 times the average
RELEVANCE_LOG_BOUND = 3.0
N_DIMENSION_STATISTICS = 5


def bounded_scales(z: torch.Tensor) -> torch.Tensor:
    """``exp(B tanh(z / B))`` for :data:`RELEVANCE_LOG_BOUND` ``B``: 1 at ``z = 0``, within ``[e^-B, e^B]``."""
    return torch.exp(RELEVANCE_LOG_BOUND * torch.tanh(z / RELEVANCE_LOG_BOUND))


def _corr(f: torch.Tensor, u: torch.Tensor, w: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Weighted correlation over the history of ``f`` ``(S, T, D)`` with ``u`` ``(S, T, 1)`` (already centred),
    weights ``w`` ``(S, T, 1)`` (0 on padding) summing to ``n`` ``(S, 1, 1)``: ``(S, D)``."""
    fc = f - (w * f).sum(1, keepdim=True) / n
    num = (w * fc * u).sum(1)
    den = ((w * fc.square()).sum(1) * (w * u.square()).sum(1)).clamp_min(1e-12).sqrt()
    return num / den


def dimension_statistics(xh: torch.Tensor, yh: torch.Tensor, valid: torch.Tensor | None) -> torch.Tensor:
    """How the history's values vary along each dimension: ``(S, D, 5)`` from points ``xh`` ``(S, T, D)``, values
    ``yh`` ``(S, T)`` (lower is better) and ``valid`` ``(S, T)`` (None: all).

    Per dimension ``j``, with ``u`` the values' centred ranks (ties share their mean rank, so a monotone transform
    of ``y`` changes nothing): the correlation of ``u`` with ``x_j`` (a trend), with ``|x_j - x*_j|`` (``x*`` the
    incumbent: do values worsen away from it along ``j``?) and with ``(x_j - mean_j)^2`` (a bowl), the first one's
    absolute value, and ``log(t) / log(100)`` for ``t`` valid points (how far to trust the rest). A dimension along
    which nothing varies gets correlations of 0."""
    S, T, D = xh.shape
    w = torch.ones(S, T, dtype=torch.bool, device=xh.device) if valid is None else valid
    y = yh.to(torch.float64)
    inf = torch.tensor(math.inf, dtype=y.dtype, device=y.device)
    y = torch.where(w, y, inf)
    less = (y.unsqueeze(2) > y.unsqueeze(1)) & w.unsqueeze(1)  # [s, i, k]: point k is strictly better than point i
    ties = (y.unsqueeze(2) == y.unsqueeze(1)) & w.unsqueeze(1)
    rank = less.sum(2) + 0.5 * (ties.sum(2) - 1)  # (S, T): mean rank among the valid points, 0 the best
    wf = w.unsqueeze(2).to(xh.dtype)
    n = wf.sum(1, keepdim=True).clamp_min(1.0)  # (S, 1, 1)
    u = rank.to(xh.dtype).unsqueeze(2)
    u = torch.where(w.unsqueeze(2), u - (wf * u).sum(1, keepdim=True) / n, torch.zeros_like(u))
    best = y.argmin(1)  # (S,): padding holds inf
    x_best = xh[torch.arange(S, device=xh.device), best].unsqueeze(1)  # (S, 1, D)
    mean = (wf * xh).sum(1, keepdim=True) / n
    trend = _corr(xh, u, wf, n)
    away = _corr((xh - x_best).abs(), u, wf, n)
    bowl = _corr((xh - mean).square(), u, wf, n)
    size = (torch.log(n.view(S, 1)) / math.log(100.0)).expand(S, D)
    return torch.stack([trend, away, bowl, trend.abs(), size], -1)


class StatisticsRelevance(nn.Module):
    """Log-scales ``(S, D)`` (before :func:`bounded_scales`) from :func:`dimension_statistics`, by one MLP shared by
    every dimension (so no column is special); its output layer starts at zero, so every scale starts at 1."""

    def __init__(self, hidden: int = 32):
        super().__init__()
        self.fc = nn.Linear(N_DIMENSION_STATISTICS, hidden)
        self.out = nn.Linear(hidden, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, xh: torch.Tensor, yh: torch.Tensor, valid: torch.Tensor | None) -> torch.Tensor:
        return self.out(torch.relu(self.fc(dimension_statistics(xh, yh, valid)))).squeeze(-1)
