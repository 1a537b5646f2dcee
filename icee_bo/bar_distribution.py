"""The predictive bar distribution: one distribution per candidate, from which PI, EI and a lower
quantile are all read, so those acquisitions cannot contradict each other.

A model with ``predictive_bars = K > 0`` (:class:`icee_bo.model.ModelConfig`) outputs, for each
candidate ``a``, ``K`` logits of a piecewise-uniform (bar, or Riemann) distribution of its
*observed* value in incumbent-relative units

    ``u(a) = (y(a) - y*) / s``,

where ``y*`` is the best observed value and ``s`` the history's standard deviation
(:func:`icee_bo.values.value_scale`, the EI head's unit). ``u < 0`` is an improvement. The bins'
borders (:func:`bar_borders`) have 0 as a border and are finest near it, so ``PI = P(u < 0)`` is the
mass of the negative bins exactly, and the ranking of late, small PIs keeps its resolution. The two
outer bins hold everything beyond ``[-NEG_RANGE, POS_RANGE]`` (the training target is clamped into
them), so every value has support.

Training (:mod:`icee_bo.training.objective`) minimises the cross-entropy of the bins against the
target distribution :func:`bin_probabilities`: the exact GP posterior predictive binned where the
prior knows it, the one bin of the sampled value elsewhere.

Shapes: ``logits`` are ``(..., K)``; everything read from them is ``(...)``.
"""

from __future__ import annotations

import math

import torch

__all__ = ["NEG_RANGE", "POS_RANGE", "UCB_QUANTILE", "bar_borders", "bin_probabilities", "cross_entropy",
           "log_probability_of_improvement", "log_expected_improvement", "quantile"]

NEG_RANGE = 8.0  # largest improvement resolved, in history standard deviations
POS_RANGE = 30.0  # largest shortfall resolved
UCB_QUANTILE = 0.1  # the quantile "pred-ucb" ranks by (lower is better: an optimistic value)
_NEG_SHARE = 3 / 8  # share of the bins below 0
_CONCENTRATION = 3.0  # sinh spacing: bins near 0 are about CONCENTRATION / sinh(CONCENTRATION) of the mean width


def bar_borders(bars: int) -> torch.Tensor:
    """``(bars + 1,)`` float64 borders from ``-NEG_RANGE`` to ``POS_RANGE``, with 0 among them and
    sinh-spaced on each side (finest at 0). Needs ``bars >= 2``."""
    if bars < 2:
        raise ValueError(f"a bar distribution needs at least 2 bars, got {bars}")
    n_neg = max(1, round(bars * _NEG_SHARE))
    n_pos = bars - n_neg
    side = lambda n, r: r * torch.sinh(_CONCENTRATION * torch.linspace(0, 1, n + 1, dtype=torch.float64)) / math.sinh(_CONCENTRATION)
    return torch.cat([-side(n_neg, NEG_RANGE).flip(0)[:-1], side(n_pos, POS_RANGE)])


def bin_probabilities(mean: torch.Tensor, std: torch.Tensor, borders: torch.Tensor) -> torch.Tensor:
    """The target distribution over the bins: a normal ``N(mean, std^2)`` binned, the outer bins
    taking the tails; ``std = 0`` gives the one bin that holds ``mean`` (a sampled value).

    Args:
        mean, std: ``(...)`` in the units of ``borders``.
        borders: ``(K + 1,)`` from :func:`bar_borders`.

    Returns:
        ``(..., K)`` float64 probabilities summing to 1.
    """
    mean, std = mean.double(), std.double()
    inner = borders[1:-1].to(mean.device)
    cdf = 0.5 * torch.erfc((mean.unsqueeze(-1) - inner) / (math.sqrt(2.0) * std.clamp_min(1e-9).unsqueeze(-1)))
    zeros, ones = torch.zeros_like(mean).unsqueeze(-1), torch.ones_like(mean).unsqueeze(-1)
    cdf = torch.cat([zeros, cdf, ones], dim=-1)  # P(u < b_k), with b_0 = -inf and b_K = +inf
    return (cdf[..., 1:] - cdf[..., :-1]).clamp_min(0.0)


def cross_entropy(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``(...)`` cross-entropy ``-sum_k target_k log p_k`` of ``(..., K)`` logits against ``(..., K)``
    target probabilities (in fp32)."""
    return -(target.to(torch.float32) * torch.log_softmax(logits.float(), dim=-1)).sum(-1)


def _n_neg(borders: torch.Tensor) -> int:
    return int((borders < 0).sum())  # bins below 0 (0 is a border)


def log_probability_of_improvement(logits: torch.Tensor, borders: torch.Tensor) -> torch.Tensor:
    """``log P(u < 0)``: the log mass of the bins below 0."""
    return torch.logsumexp(torch.log_softmax(logits.float(), -1)[..., :_n_neg(borders)], dim=-1)


def log_expected_improvement(logits: torch.Tensor, borders: torch.Tensor) -> torch.Tensor:
    """``log E[max(0, -u)]``, in the units of ``u`` (history standard deviations): each negative
    bin's mass times its mean improvement (its midpoint's magnitude; the outer bin counts as its own
    midpoint, so an improvement beyond ``NEG_RANGE`` is under-counted)."""
    k = _n_neg(borders)
    gain = -0.5 * (borders[:k] + borders[1:k + 1])  # > 0
    logp = torch.log_softmax(logits.float(), -1)[..., :k]
    return torch.logsumexp(logp + torch.log(gain.to(logp)), dim=-1)


def quantile(logits: torch.Tensor, borders: torch.Tensor, level: float = UCB_QUANTILE) -> torch.Tensor:
    """The ``level`` quantile of ``u`` (piecewise-linear inverse CDF of the bars)."""
    p = torch.softmax(logits.float(), -1)
    cdf = torch.cumsum(p, -1)
    b = borders.to(p)
    k = torch.searchsorted(cdf, torch.full_like(cdf[..., :1], level)).clamp_max(p.shape[-1] - 1)  # the bin holding it
    below = torch.gather(cdf, -1, k) - torch.gather(p, -1, k)
    frac = ((level - below) / torch.gather(p, -1, k).clamp_min(1e-30)).clamp(0.0, 1.0)
    return (b[k] + frac * (b[k + 1] - b[k])).squeeze(-1)
