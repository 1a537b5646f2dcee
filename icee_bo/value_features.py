"""Order-invariant value features of the history tokens of :class:`icee_bo.model.ICEEModel`.

History tokens carry order-invariant features only (standardised value, gap to the incumbent,
incumbent flag, log history size[, the normal score of the rank]); the return-to-go of past
evaluations is a function of their order and carries no information about PI given the set.
"""

from __future__ import annotations

import math

import torch

from icee_bo.values import standardize

__all__ = ["VALUE_FEATURES", "N_HIST_FEATURES", "ROBUST_CLIP", "history_features", "robust_z"]

VALUE_FEATURES = ("z", "z+rank", "rank", "robust+rank")
# "z": z, z - z_min, is_best, log(1 + t); "z+rank": also the normal score of the rank;
# "rank": the same four with the normal score of the rank in place of z (a function of the ranks only);
# "robust+rank": as "z+rank" with z replaced by asinh of the values' robust z-score (median and MAD)
N_HIST_FEATURES = {"z": 4, "z+rank": 5, "rank": 4, "robust+rank": 5}
ROBUST_CLIP = 6.0  # asinh(r) beyond +-6 (|r| > ~200) is clipped: the rank feature still orders the extremes


def robust_z(y: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``asinh((y - median) / (1.4826 MAD))`` of each row's valid values, float64 (0 where invalid).

    Median and MAD move with ``y -> a y + b`` (``a > 0``), so the feature does not. Unlike the
    z-score, one outlier (a 1e300 penalty) neither shrinks the other values to one float nor sets
    the scale, and asinh, clipped at :data:`ROBUST_CLIP`, keeps the outlier's own feature moderate.
    When more than half the values tie (MAD 0) the scale is the mean absolute deviation from the
    median (x1.2533, so both estimate a normal's standard deviation); a constant row gives 0.
    """
    y64 = torch.where(valid, y.to(torch.float64), 0.0)
    big = y64.abs().amax(1, keepdim=True)
    u = y64 / torch.where(big > 0, big, torch.ones_like(big))  # in [-1, 1]: no overflow below
    nan = torch.full_like(u, math.nan)
    med = torch.where(valid, u, nan).nanmedian(1, keepdim=True).values
    dev = torch.where(valid, (u - med).abs(), nan)
    mad = 1.4826 * dev.nanmedian(1, keepdim=True).values
    mean_dev = 1.2533 * torch.nansum(dev, 1, keepdim=True) / valid.sum(1, keepdim=True).clamp_min(1)
    scale = torch.where(mad > 0, mad, mean_dev)
    flat = scale <= 1e-13 * med.abs().clamp_min(1e-300)
    r = torch.where(valid & ~flat, (u - med) / torch.where(flat, torch.ones_like(scale), scale), 0.0)
    return torch.asinh(r).clamp(-ROBUST_CLIP, ROBUST_CLIP)


def history_features(y: torch.Tensor, valid: torch.Tensor, kind: str = "z") -> torch.Tensor:
    """Order-invariant value features of each history token.

    ``y`` is standardised by :func:`standardize` (float64), so features (and hence decisions)
    do not change under ``y -> a y + b`` with ``a > 0``. With ``kind="z+rank"`` a fifth
    feature, the normal score ``Φ^{-1}((rank - 1/2) / t)`` of each value, is unchanged by
    any increasing transform of ``y``. Ranks and the best flag are taken from the raw values
    in float64, before any scaling: an outlier (a 1e300 penalty) shrinks the other values'
    z-scores to one float but does not merge their ranks or flag them all best.

    Args:
        y: ``(S, T)`` values, lower is better; entries where ``valid`` is False are ignored.
        valid: ``(S, T)`` bool mask of the history entries of each row (at least one).
        kind: one of :data:`VALUE_FEATURES`.

    Returns:
        ``(S, T, 4 or 5)`` float32 features: z, z - min z, 1[y == min y], log(1 + t)[, rank score]
        (``"rank"``: the normal score in place of z in the first three; ``"robust+rank"``:
        :func:`robust_z` in place of z).
    """
    z64 = robust_z(y, valid) if kind == "robust+rank" else standardize(y, valid)[0]
    key = torch.where(valid, y.to(torch.float64), math.inf)  # raw values: ranks and the best flag
    v = valid.float()
    n = v.sum(1, keepdim=True).clamp_min(1.0)
    zmin = torch.where(valid, z64, math.inf).min(1, keepdim=True).values
    gap = (z64 - zmin).float()
    is_best = (key <= key.min(1, keepdim=True).values).float()
    z = z64.float()
    logt = torch.log1p(n).expand_as(z) / math.log(101.0)
    if kind == "z":
        return torch.stack([z, gap, is_best, logt], dim=-1) * v.unsqueeze(-1)
    # rank with ties averaged: count of smaller plus half the equal ones (O(T^2), T <= a few hundred)
    less = (key.unsqueeze(2) > key.unsqueeze(1)).to(torch.float64)  # (S, T, T): key_j < key_i
    equal = (key.unsqueeze(2) == key.unsqueeze(1)).to(torch.float64)
    rank = (less * valid.unsqueeze(1)).sum(2) + 0.5 * (equal * valid.unsqueeze(1)).sum(2)  # in (0, t)
    p = (rank / n.to(torch.float64)).clamp(1e-6, 1 - 1e-6)
    score = math.sqrt(2.0) * torch.erfinv(2 * p - 1)  # (S, T) float64 normal scores
    if kind in ("z+rank", "robust+rank"):
        feats = [z, gap, is_best, logt, score.float()]
    else:  # "rank": every value feature from the normal scores, none from the values themselves
        smin = torch.where(valid, score, math.inf).min(1, keepdim=True).values
        sgap = score - smin
        feats = [score.float(), sgap.float(), (sgap <= 0).float(), logt]
    return torch.stack(feats, dim=-1) * v.unsqueeze(-1)
