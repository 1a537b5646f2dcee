"""Standardisation of observed values: the one place it is done.

The model's value features, the units of its EI output, its training targets and the GP
baselines all standardise through :func:`standardize`, so every method sees
``y -> a y + b`` (``a > 0``) as the same problem, at any magnitude float64 can hold.
"""

from __future__ import annotations

import torch

__all__ = ["standardize", "value_scale"]


def standardize(y: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Location and scale of each row's valid values, computed in float64 without overflow.

    The one place values are standardised: the model's features, its EI units and the GP
    baselines all use it, so ``y -> a y + b`` (``a > 0``) changes none of them. Values are
    divided by their largest magnitude before the mean and variance are taken, so
    ``|y|`` up to ~1e308 neither overflows nor loses the spread.

    Args:
        y: ``(S, T)`` values (any float dtype); entries where ``valid`` is False are ignored.
        valid: ``(S, T)`` bool, at least one True per row.

    Returns:
        ``z`` ``(S, T)`` float64 standardised values (0 where invalid, and 0 for a row whose
        values are all equal), ``mean`` and ``std`` ``(S, 1)`` float64, in the units of ``y``
        (``std`` is 1 for a constant row, so ``z`` is then 0).
    """
    y = torch.where(valid, y.to(torch.float64), 0.0)
    v = valid.to(torch.float64)
    n = v.sum(1, keepdim=True).clamp_min(1.0)
    big = y.abs().amax(1, keepdim=True)
    big = torch.where(big > 0, big, torch.ones_like(big))
    u = y / big  # (S, T) in [-1, 1]
    mu = (u * v).sum(1, keepdim=True) / n
    var = ((u - mu).square() * v).sum(1, keepdim=True) / n
    # a spread below float64 resolution of the values is no spread: the row is constant
    flat = var.sqrt() <= 1e-13 * mu.abs().clamp_min(1e-300)
    sd = torch.where(flat | (var <= 0), torch.ones_like(var), var.sqrt())
    z = torch.where(valid & ~flat, (u - mu) / sd, 0.0)
    return z, mu * big, torch.where(flat | (var <= 0), torch.ones_like(var), sd * big)


def value_scale(y: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``(S, 1)`` float64 unit of the EI output: the history's standard deviation (1 when constant)."""
    return standardize(y, valid)[2]
