"""The exact GP posterior of a task and its probability and expected improvement.

These use the prior's own hyperparameters (those that generated the task), so they are the
targets an ICEE model learns (:mod:`icee_bo.data`) and the oracle baseline's rule
(:mod:`icee_bo.baselines.oracle`).
"""

from __future__ import annotations

import math

import torch

from icee_bo.priors.kernels import kernel_matrix

__all__ = ["posterior_predictive", "exact_expected_improvement", "exact_probability_of_improvement"]


def posterior_predictive(
    x_hist: torch.Tensor, y_hist: torch.Tensor, valid: torch.Tensor, x: torch.Tensor, lengthscale: torch.Tensor,
    outputscale: torch.Tensor, kernel: torch.Tensor, noise_std: torch.Tensor, cat: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Exact GP predictive mean and variance of the *observed* value at query points, batched.

    Zero prior mean and the task's own kernel, lengthscales, output scale and noise (the
    prior that generated it). Padding entries of the history (``valid`` False) are removed
    exactly: their rows and columns become the identity and their values 0.

    Args:
        x_hist: ``(S, T, D)``; y_hist: ``(S, T)``; valid: ``(S, T)`` bool;
        x: ``(S, Q, D)`` query points; lengthscale: ``(S, D)`` (inf for inactive dims);
        outputscale, noise_std: ``(S,)``; kernel: ``(S,)`` index into :data:`~icee_bo.priors.kernels.KERNELS`;
        cat: ``(S, D)`` bool categorical dimensions or None (see :func:`kernel_matrix`).

    Returns:
        ``mean`` and ``var`` ``(S, Q)`` float64 (``var`` includes the noise variance).
    """
    active = ~torch.isinf(lengthscale)
    ls = torch.where(active, lengthscale, torch.ones_like(lengthscale)).to(torch.float64)
    os_ = outputscale.to(torch.float64)
    nv = noise_std.to(torch.float64).square()
    m = valid.to(torch.float64)
    Khh = kernel_matrix(x_hist, x_hist, ls, os_, kernel, cat, active) * (m.unsqueeze(2) * m.unsqueeze(1))
    # noise plus a 1e-6 relative jitter (repeated coordinates of grid designs make Khh singular)
    diag = (nv + 1e-6 * os_).view(-1, 1) * m + (1.0 - m)
    Khh = Khh + torch.diag_embed(diag)
    Kqh = kernel_matrix(x, x_hist, ls, os_, kernel, cat, active) * m.unsqueeze(1)  # (S, Q, T)
    A = torch.linalg.solve(Khh, Kqh.transpose(1, 2))  # (S, T, Q)
    y = torch.where(valid, y_hist.to(torch.float64), 0.0)
    mean = (A * y.unsqueeze(2)).sum(1)
    var = (os_ + nv).view(-1, 1) - (Kqh.transpose(1, 2) * A).sum(1)
    return mean, var.clamp_min(1e-12 * os_.view(-1, 1))


def _normal_pdf_cdf(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.exp(-0.5 * u.square()) / math.sqrt(2 * math.pi), 0.5 * torch.erfc(-u / math.sqrt(2.0))


def exact_expected_improvement(mean: torch.Tensor, var: torch.Tensor, incumbent: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """PI and EI of a Gaussian predictive below ``incumbent`` (minimisation).

    Args:
        mean, var: ``(..., Q)``; incumbent: ``(...)`` best observed value.

    Returns:
        ``PI = P(y < y*)`` and ``EI = E[max(0, y* - y)]``, each ``(..., Q)`` float64.
    """
    sd = var.sqrt()
    gap = incumbent.to(torch.float64).unsqueeze(-1) - mean
    u = gap / sd
    pdf, cdf = _normal_pdf_cdf(u)
    return cdf, (sd * pdf + gap * cdf).clamp_min(0.0)


def exact_probability_of_improvement(
    x_hist: torch.Tensor, y_hist: torch.Tensor, x: torch.Tensor, lengthscale: torch.Tensor,
    outputscale: float, kernel: int, noise_std: float = 0.0,
) -> torch.Tensor:
    """PI of every point under the GP prior that generated the task (the target ICEE learns).

    ``PI(a | H) = P(y(a) < min_j y_j | H)`` with the exact GP posterior of the observed value
    (zero mean, known kernel and noise); one task, see :func:`posterior_predictive`.

    Args:
        x_hist: ``(t, D)`` evaluated points; y_hist: ``(t,)`` their observed values;
        x: ``(N, D)`` query points; lengthscale: ``(D,)`` (inf for inactive dims);
        outputscale, kernel (index into :data:`~icee_bo.priors.kernels.KERNELS`), noise_std: the task's hyperparameters.

    Returns:
        ``(N,)`` float64 probabilities.
    """
    mean, var = posterior_predictive(
        x_hist.double().unsqueeze(0), y_hist.double().unsqueeze(0), torch.ones(1, len(x_hist), dtype=torch.bool),
        x.double().unsqueeze(0), lengthscale.view(1, -1), torch.tensor([float(outputscale)]),
        torch.tensor([int(kernel)]), torch.tensor([float(noise_std)]))
    return exact_expected_improvement(mean, var, y_hist.double().min().view(1))[0][0]
