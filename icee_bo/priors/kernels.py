"""The GP prior's stationary kernels (RBF, Matérn-5/2, with an overlap term for categorical
dimensions; joint or additive over the dimensions) and a Cholesky factorisation that never fails."""

from __future__ import annotations

import math

import torch

from icee_bo.distances import add_level_mismatch

__all__ = ["KERNELS", "ADDITIVE", "kernel_matrix", "robust_cholesky"]

# an "-additive" kernel is the mean over the active dimensions of one-dimensional kernels of the same family
# (Kandasamy et al. 2015, additive GP-UCB): f is a sum of functions of one coordinate each
KERNELS = ("rbf", "matern52", "rbf-additive", "matern52-additive")
ADDITIVE = 2  # kernel indices from this one on are additive; ``index % ADDITIVE`` is the family


def _family(r2: torch.Tensor, matern: bool) -> torch.Tensor:
    """The RBF or Matérn-5/2 correlation at squared scaled distances ``r2`` (overwritten)."""
    if not matern:
        return torch.exp(r2.mul_(-0.5))
    s5 = r2.sqrt().mul_(math.sqrt(5.0))
    return (1.0 + s5 + (5.0 / 3.0) * r2).mul_(torch.exp(-s5))


def kernel_matrix(
    x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor, outputscale: torch.Tensor, kernel: torch.Tensor,
    cat: torch.Tensor | None = None, active: torch.Tensor | None = None,
) -> torch.Tensor:
    """Batched stationary kernel.

    Args:
        x1: ``(B, N, D)``; x2: ``(B, M, D)``; lengthscale: ``(B, D)``;
        outputscale: ``(B,)``; kernel: ``(B,)`` index into :data:`KERNELS`;
        cat: ``(B, D)`` bool categorical dimensions (a level mismatch adds ``1 / lengthscale^2``
            to the squared distance), or None.
        active: ``(B, D)`` bool dimensions an additive kernel averages over (padding excluded);
            None: all ``D``. Joint kernels ignore it (a padded coordinate is 0 in every row).

    Returns:
        ``(B, N, M)`` float64 kernel matrices.
    """
    ls = lengthscale.to(torch.float64).unsqueeze(1)  # (B, 1, D)
    x1, x2 = x1.to(torch.float64), x2.to(torch.float64)
    additive = kernel >= ADDITIVE
    if bool(additive.any()):
        out = torch.empty(x1.shape[0], x1.shape[1], x2.shape[1], dtype=torch.float64)
        joint = ~additive
        if bool(joint.any()):
            sub = lambda v: None if v is None else v[joint]
            out[joint] = kernel_matrix(x1[joint], x2[joint], lengthscale[joint], outputscale[joint], kernel[joint],
                                       sub(cat))
        rows = additive.nonzero().squeeze(1)
        out[rows] = _additive(x1[rows], x2[rows], ls[rows], kernel[rows] % ADDITIVE == 1,
                              None if cat is None else cat[rows], None if active is None else active[rows]
                              ).mul_(outputscale[rows].to(torch.float64).view(-1, 1, 1))
        return out
    if cat is not None and bool(cat.any()):
        keep = (~cat).unsqueeze(1).to(torch.float64)
        r2 = torch.cdist(x1 * keep / ls, x2 * keep / ls).square_()
        add_level_mismatch(r2, x1, x2, torch.where(cat, ls.squeeze(1).square().reciprocal(), 0.0))  # overlap kernel
    else:
        r2 = torch.cdist(x1 / ls, x2 / ls).square_()  # (B, N, M)
    out = torch.empty_like(r2)
    rbf = kernel == 0
    if rbf.any():
        out[rbf] = _family(r2[rbf], False)
    if (~rbf).any():
        out[~rbf] = _family(r2[~rbf], True)
    return out.mul_(outputscale.to(torch.float64).view(-1, 1, 1))


def _additive(x1, x2, ls, matern, cat, active) -> torch.Tensor:
    """``(B, N, M)`` unit-variance additive kernels: the mean over active dimensions of each dimension's
    correlation (``matern`` ``(B,)``: Matérn-5/2 rows, else RBF; a categorical dimension's squared
    distance is ``1 / lengthscale^2`` on a level mismatch, 0 on a match)."""
    B, D = x1.shape[0], x1.shape[2]
    w = torch.ones(B, D, dtype=torch.float64) if active is None else active.to(torch.float64)
    w = w / w.sum(1, keepdim=True).clamp_min(1.0)
    out = torch.zeros(B, x1.shape[1], x2.shape[1], dtype=torch.float64)
    families = [(rows, m) for m in (False, True) if len(rows := (matern == m).nonzero().squeeze(1))]
    for j in w.ne(0).any(0).nonzero().squeeze(1).tolist():  # one (B, N, M) pass per dimension some row uses
        a, b = x1[..., j].unsqueeze(2), x2[..., j].unsqueeze(1)
        r2 = ((a - b) / ls[:, :, j].unsqueeze(2)).square_()
        if cat is not None and bool(cat[:, j].any()):
            mism = (a != b).to(torch.float64) / ls[:, :, j].unsqueeze(2).square()
            r2 = torch.where(cat[:, j].view(-1, 1, 1), mism, r2)
        for rows, is_matern in families:
            k = _family(r2 if len(rows) == B else r2[rows], is_matern).mul_(w[rows, j].view(-1, 1, 1))
            if len(rows) == B:
                out += k
            else:
                out.index_add_(0, rows, k)
    return out


def robust_cholesky(K: torch.Tensor, max_tries: int = 6) -> torch.Tensor:
    """Lower factor ``L`` with ``L L^T ≈ K`` that never fails.

    Tries float64 Cholesky with jitter growing from 1e-8 to 1e-3 times the mean
    diagonal; matrices that still fail fall back to a clamped eigendecomposition
    (``L = V sqrt(max(λ, 0))``, not triangular but a valid square root).

    Args:
        K: ``(B, N, N)`` symmetric positive semi-definite matrices.

    Returns:
        ``(B, N, N)`` float64 square roots.
    """
    K = K.to(torch.float64)
    n = K.shape[-1]
    eye = torch.eye(n, dtype=K.dtype)
    scale = K.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-12).view(-1, 1, 1)
    L = torch.zeros_like(K)
    todo = torch.ones(K.shape[0], dtype=torch.bool)
    for i in range(max_tries):
        jitter = 1e-8 * 10.0**i
        idx = todo.nonzero().squeeze(-1)
        Li, info = torch.linalg.cholesky_ex(K[idx] + jitter * scale[idx] * eye)
        ok = info == 0
        L[idx[ok]] = Li[ok]
        todo[idx[ok]] = False
        if not todo.any():
            return L
    idx = todo.nonzero().squeeze(-1)
    evals, evecs = torch.linalg.eigh(K[idx])
    L[idx] = evecs * evals.clamp_min(0.0).sqrt().unsqueeze(-2)
    return L
