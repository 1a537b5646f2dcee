"""Order-invariant value features of the history tokens of :class:`icee_bo.model.ICEEModel`.

History tokens carry order-invariant features only (standardised value, gap to the incumbent,
incumbent flag, log history size[, the normal score of the rank]); the return-to-go of past
evaluations is a function of their order and carries no information about PI given the set.
"""

from __future__ import annotations

import math

import torch

from icee_bo.values import standardize

__all__ = ["VALUE_FEATURES", "N_HIST_FEATURES", "history_features"]

VALUE_FEATURES = ("z", "z+rank", "rank")
# "z": z, z - z_min, is_best, log(1 + t); "z+rank": also the normal score of the rank;
# "rank": the same four with the normal score of the rank in place of z (a function of the ranks only)
N_HIST_FEATURES = {"z": 4, "z+rank": 5, "rank": 4}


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
        (``"rank"``: the normal score in place of z in the first three).
    """
    z64 = standardize(y, valid)[0]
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
    if kind == "z+rank":
        feats = [z, gap, is_best, logt, score.float()]
    else:  # "rank": every value feature from the normal scores, none from the values themselves
        smin = torch.where(valid, score, math.inf).min(1, keepdim=True).values
        sgap = score - smin
        feats = [score.float(), sgap.float(), (sgap <= 0).float(), logt]
    return torch.stack(feats, dim=-1) * v.unsqueeze(-1)
