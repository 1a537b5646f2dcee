"""The GP prior's stationary kernels (RBF, Matérn-5/2, with an overlap term for categorical
dimensions) and a Cholesky factorisation that never fails."""

from __future__ import annotations

import math

import torch

from icee_bo.distances import add_level_mismatch

__all__ = ["KERNELS", "kernel_matrix", "robust_cholesky"]

KERNELS = ("rbf", "matern52")


def kernel_matrix(
    x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor, outputscale: torch.Tensor, kernel: torch.Tensor,
    cat: torch.Tensor | None = None,
) -> torch.Tensor:
    """Batched stationary kernel.

    Args:
        x1: ``(B, N, D)``; x2: ``(B, M, D)``; lengthscale: ``(B, D)``;
        outputscale: ``(B,)``; kernel: ``(B,)`` index into :data:`KERNELS`;
        cat: ``(B, D)`` bool categorical dimensions (a level mismatch adds ``1 / lengthscale^2``
            to the squared distance), or None.

    Returns:
        ``(B, N, M)`` float64 kernel matrices.
    """
    ls = lengthscale.to(torch.float64).unsqueeze(1)  # (B, 1, D)
    x1, x2 = x1.to(torch.float64), x2.to(torch.float64)
    if cat is not None and bool(cat.any()):
        keep = (~cat).unsqueeze(1).to(torch.float64)
        r2 = torch.cdist(x1 * keep / ls, x2 * keep / ls).square_()
        add_level_mismatch(r2, x1, x2, torch.where(cat, ls.squeeze(1).square().reciprocal(), 0.0))  # overlap kernel
    else:
        r2 = torch.cdist(x1 / ls, x2 / ls).square_()  # (B, N, M)
    out = torch.empty_like(r2)
    rbf = kernel == 0
    if rbf.any():
        out[rbf] = torch.exp(r2[rbf].mul_(-0.5))
    if (~rbf).any():
        r2m = r2[~rbf]
        s5 = r2m.sqrt().mul_(math.sqrt(5.0))
        out[~rbf] = (1.0 + s5 + (5.0 / 3.0) * r2m).mul_(torch.exp(-s5))
    return out.mul_(outputscale.to(torch.float64).view(-1, 1, 1))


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
