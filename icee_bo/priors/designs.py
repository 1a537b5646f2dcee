"""Candidate designs of the GP prior's tasks (:class:`icee_bo.priors.gp.GPPriorConfig`'s ``designs``): where a
task's candidates lie, and which of its columns are categorical."""

from __future__ import annotations

import math

import torch

__all__ = ["DESIGNS", "DEFAULT_DESIGNS", "candidates"]

DESIGNS = ("uniform", "sobol", "grid", "table", "levels")
DEFAULT_DESIGNS = ("uniform", "sobol", "grid")


def _snap(u: torch.Tensor, levels: torch.Tensor) -> torch.Tensor:
    """Uniform ``u`` in [0, 1) onto each column's ``levels`` evenly spaced codes ``k / (L - 1)``."""
    return torch.floor(u * levels) / (levels - 1)


def candidates(design: str, n: int, d: int, gen: torch.Generator,
               categorical_prob: float = 0.0) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``(n, d)`` candidates of one task and its ``(d,)`` categorical flags (None: none)."""
    if design == "uniform":
        return torch.rand(n, d, generator=gen, dtype=torch.float64), None
    if design == "sobol":
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
        return torch.quasirandom.SobolEngine(d, scramble=True, seed=seed).draw(n).to(torch.float64), None
    if design == "table":  # columns with few levels, mixed with continuous ones
        u = torch.rand(n, d, generator=gen, dtype=torch.float64)
        grid = torch.rand(d, generator=gen) < 0.6
        levels = torch.randint(2, 9, (d,), generator=gen).to(torch.float64)
        snapped = _snap(u, levels)
        cat = None
        if categorical_prob > 0:  # draws nothing when off: old data streams are unchanged
            cat = grid & (torch.rand(d, generator=gen) < categorical_prob)
        return torch.where(grid, snapped, u), cat
    if design == "levels":  # every column a grid of 2-8 levels, each categorical with categorical_prob
        levels = torch.randint(2, 9, (d,), generator=gen).to(torch.float64)
        snapped = _snap(torch.rand(n, d, generator=gen, dtype=torch.float64), levels)
        cat = torch.rand(d, generator=gen) < categorical_prob if categorical_prob > 0 else None
        return snapped, cat
    # grid: a random subset of the smallest lattice with at least n points
    m = max(2, math.ceil(n ** (1.0 / d)))
    cells = torch.randint(0, m, (n, d), generator=gen)
    return cells.to(torch.float64) / (m - 1), None
