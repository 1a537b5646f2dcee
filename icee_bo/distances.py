"""The categorical part of the distance: weighted counts of level mismatches.

One rule, shared by the prior's overlap kernel (:func:`icee_bo.priors.kernel_matrix`, weight
``1 / lengthscale^2``) and the model's distance bias (:func:`icee_bo.attention.mismatch`, weight ``1 / d``).
"""

from __future__ import annotations

import torch

__all__ = ["add_level_mismatch"]


def add_level_mismatch(out: torch.Tensor, x1: torch.Tensor, x2: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Add ``sum_j weight[b, j] * 1[x1[b, n, j] != x2[b, m, j]]`` to ``out[b, n, m]``, in place.

    Only rows and columns with a nonzero weight are visited (one ``(rows, N, M)`` pass per column);
    levels are compared by their codes, so equal levels must carry bit-identical codes.

    Args:
        out: ``(B, N, M)`` accumulator; x1: ``(B, N, D)``; x2: ``(B, M, D)``; weight: ``(B, D)``
            (zero for continuous dimensions).

    Returns:
        ``out``.
    """
    rows = weight.ne(0).any(1).nonzero().squeeze(1)
    if len(rows) == 0:
        return out
    every = len(rows) == out.shape[0]
    w, a, b = (weight, x1, x2) if every else (weight[rows], x1[rows], x2[rows])
    part = out if every else out[rows]
    for j in w.ne(0).any(0).nonzero().squeeze(1).tolist():
        part += (a[..., j].unsqueeze(2) != b[..., j].unsqueeze(1)) * w[:, j].view(-1, 1, 1)
    if not every:
        out.index_copy_(0, rows, part)
    return out
