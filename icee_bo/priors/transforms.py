"""What a task of the GP prior is beyond its GP draw: input warps of its coordinates, a known bowl-shaped
prior mean, and a monotone warp of its values (:class:`~icee_bo.priors.gp.GPPriorConfig` describes each), and
the log-uniform draws they share with the prior's scales.

Each function takes its draws from ``gen`` only when its option is on, so data streams without it are unchanged.
"""

from __future__ import annotations

import math

import torch

__all__ = ["log_uniform", "monotone_warp", "tail_warp", "input_warp", "bowl_mean", "output_warp", "quantize"]


def log_uniform(lo: float, hi: float, shape, gen: torch.Generator) -> torch.Tensor:
    """float64 draws of ``shape``, log-uniform in ``[lo, hi]``."""
    u = torch.rand(shape, generator=gen, dtype=torch.float64)
    return torch.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))


def monotone_warp(f: torch.Tensor, y: torch.Tensor, a: torch.Tensor, b: torch.Tensor):
    """Kumaraswamy-CDF warp of each row, after scaling by the row's range (of ``f`` and ``y`` together).

    Args:
        f, y: ``(B, N)`` noise-free and observed values; a, b: ``(B, 1)`` positive shapes.

    Returns:
        The warped ``(f, y)``, both strictly increasing functions of the inputs, in [0, 1].
    """
    lo = torch.minimum(f.min(1, keepdim=True).values, y.min(1, keepdim=True).values)
    hi = torch.maximum(f.max(1, keepdim=True).values, y.max(1, keepdim=True).values)
    span = (hi - lo).clamp_min(1e-12)

    def w(v):
        u = ((v - lo) / span).clamp(1e-9, 1 - 1e-9)
        return 1 - (1 - u**a) ** b

    return w(f), w(y)


def input_warp(cfg, x: torch.Tensor, active: torch.Tensor, cat: torch.Tensor,
                gen: torch.Generator) -> torch.Tensor | None:
    """The latent inputs the GP sees (a Kumaraswamy warp of some continuous dimensions), or None."""
    if cfg.input_warp_prob <= 0:
        return None
    B, _, D = x.shape
    warp_dim = (torch.rand(B, 1, D, generator=gen) < cfg.input_warp_prob)
    ia = log_uniform(1 / cfg.input_warp_strength, cfg.input_warp_strength, (B, 1, D), gen)
    ib = log_uniform(1 / cfg.input_warp_strength, cfg.input_warp_strength, (B, 1, D), gen)
    u = x.clamp(1e-9, 1 - 1e-9)
    return torch.where(warp_dim & (active & ~cat).unsqueeze(1), 1 - (1 - u**ia) ** ib, x)


def bowl_mean(cfg, xk: torch.Tensor, along: torch.Tensor, outputscale: torch.Tensor,
              gen: torch.Generator) -> torch.Tensor | None:
    """The known prior mean ``(B, N)`` of the tasks with a bowl (zero on the others), or None; see ``bowl_prob``.
    ``along`` ``(B, D)``: the dimensions the bowl curves along (relevant and ordered)."""
    if cfg.bowl_prob <= 0:  # draws nothing when off: old data streams are unchanged
        return None
    B, _, D = xk.shape
    has = torch.rand(B, generator=gen) < cfg.bowl_prob
    lo, hi = cfg.bowl_centre_range
    centre = lo + (hi - lo) * torch.rand(B, 1, D, generator=gen, dtype=torch.float64)
    w = torch.where(along, log_uniform(0.1, 1.0, (B, D), gen), 0.0)
    w = w / w.sum(1, keepdim=True).clamp_min(1e-12)
    amp = log_uniform(*cfg.bowl_amplitude, (B,), gen) * outputscale.sqrt()
    k_lo, k_hi = cfg.bowl_basins
    used = torch.ones(B, 1, dtype=torch.bool)
    if k_hi > 1:  # draws nothing for single bowls, so their data streams are unchanged
        # each task's basin count, uniform in [k_lo, k_hi]: the first basin is the single bowl's, those past the
        # count are masked out
        count = torch.randint(k_lo, k_hi + 1, (B,), generator=gen)
        centre = torch.cat([centre, lo + (hi - lo) * torch.rand(B, k_hi - 1, D, generator=gen, dtype=torch.float64)], 1)
        used = torch.arange(k_hi).unsqueeze(0) < count.unsqueeze(1)  # (B, k_hi)
    basins = (w[:, None, None] * (xk.double().unsqueeze(1) - centre.unsqueeze(2)).square()).sum(-1)  # (B, k, N)
    bowl = torch.where(used.unsqueeze(2), basins, torch.inf).amin(1)  # (B, N): the lowest basin
    return torch.where(has, amp, 0.0).unsqueeze(1) * bowl


def _on_rows(rows: torch.Tensor, new: tuple, old: tuple) -> tuple:
    """Each ``(B, N)`` tensor of ``new`` on the ``(B,)`` ``rows``, its ``old`` counterpart elsewhere."""
    return tuple(torch.where(rows.unsqueeze(1), n, o) for n, o in zip(new, old))


def output_warp(cfg, f: torch.Tensor, y: torch.Tensor, gen: torch.Generator):
    """``f`` and ``y`` through the monotone output warps (``warp_prob``, ``tail_warp_prob``) on some
    tasks, and which ``(B,)``. Every warp is strictly increasing, so it keeps the order of the values."""
    B = f.shape[0]
    warped = torch.zeros(B, dtype=torch.bool)
    if cfg.warp_prob > 0:  # draws nothing otherwise, so warp-free data streams are unchanged
        kum = torch.rand(B, generator=gen) < cfg.warp_prob
        a = log_uniform(1 / cfg.warp_strength, cfg.warp_strength, (B, 1), gen)
        b = log_uniform(1 / cfg.warp_strength, cfg.warp_strength, (B, 1), gen)
        f, y = _on_rows(kum, monotone_warp(f, y, a, b), (f, y))
        warped |= kum
    if cfg.tail_warp_prob > 0:  # likewise
        tail = torch.rand(B, generator=gen) < cfg.tail_warp_prob
        sign = torch.where(torch.rand(B, 1, generator=gen) < 0.5, -1.0, 1.0).double()
        lam = sign * log_uniform(*cfg.tail_warp_range, (B, 1), gen)
        f, y = _on_rows(tail, tail_warp(f, y, lam), (f, y))
        warped |= tail
    return f, y, warped


def tail_warp(f: torch.Tensor, y: torch.Tensor, lam: torch.Tensor):
    """``expm1(lam z) / lam`` of each row's z-scores ``z`` (by the mean and deviation of ``f``): a heavy
    upper tail for ``lam > 0`` (values spanning decades, as Rosenbrock's), narrow deep wells for
    ``lam < 0`` (a few values far below the rest, as Ackley's or Shekel's).

    Args:
        f, y: ``(B, N)`` noise-free and observed values; lam: ``(B, 1)`` float64, non-zero.

    Returns:
        The warped ``(f, y)`` in the input's dtype, strictly increasing functions of the inputs.
    """
    f64 = f.double()
    mu = f64.mean(1, keepdim=True)
    sd = f64.std(1, keepdim=True).clamp_min(1e-12)

    def w(v):
        return (torch.expm1(lam * (v.double() - mu) / sd) / lam).to(v.dtype)

    return w(f), w(y)


def quantize(cfg, f: torch.Tensor, y: torch.Tensor, gen: torch.Generator):
    """``f`` and ``y`` rounded down to ``K`` equal steps of each row's observed range on some tasks
    (``quantize_prob``; ``K`` log-uniform in ``quantize_levels``), and which ``(B,)``.

    Scores such as a cross-validated accuracy take few distinct values, so an HPO table holds plateaus: runs
    of configurations with exactly the same score. A GP draw never ties; on these tasks many candidates tie,
    and improving means reaching a lower step, not matching the incumbent's. Rounding down is
    non-decreasing, so the order is kept where it does not tie; the posterior given the rounded values is not
    Gaussian, so these tasks' labels are sampled (the caller marks them not exact)."""
    B = f.shape[0]
    if cfg.quantize_prob <= 0:  # draws nothing: quantisation-free data streams are unchanged
        return f, y, torch.zeros(B, dtype=torch.bool)
    rows = torch.rand(B, generator=gen) < cfg.quantize_prob
    k = torch.floor(log_uniform(float(cfg.quantize_levels[0]), float(cfg.quantize_levels[1]) + 1.0, (B, 1), gen))
    lo, hi = y.amin(1, keepdim=True), y.amax(1, keepdim=True)
    step = ((hi - lo) / k).clamp_min(1e-12)
    snap = lambda v: lo + torch.floor((v - lo) / step).clamp(0, None) * step
    return (*_on_rows(rows, (snap(f).to(f.dtype), snap(y).to(y.dtype)), (f, y)), rows)
