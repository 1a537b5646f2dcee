"""A prior built from the user's own tasks: candidate tables ``(X, y)``.

Each training task is one table, subsampled to ``n`` rows; its function is the table
itself (the values at the sampled rows). Inputs are scaled to the unit cube by each
table's bounds, as the optimiser does at run time, and zero-padded to ``pad_to``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from icee_bo.candidates import as_candidate_array, to_unit_cube
from icee_bo.priors.gp import TaskBatch
from icee_bo.errors import InputError

__all__ = ["TablePrior", "load_tables"]


@dataclass
class TablePrior:
    """Tasks drawn from a list of tables.

    Args:
        tables: list of ``(X, y)`` with ``X`` ``(N_i, d_i)`` and ``y`` ``(N_i,)``, lower is better.
        pad_to: the model's ``d_max``.

    Calling it as ``prior(batch_size, n, gen)`` returns a :class:`TaskBatch`; ``n`` is
    capped by the smallest table.

    Example:
        >>> import numpy as np, torch
        >>> prior = TablePrior([(np.random.rand(50, 3), np.random.rand(50))])
        >>> prior(4, 20, torch.Generator().manual_seed(0)).x.shape
        torch.Size([4, 20, 8])
    """

    tables: list
    pad_to: int = 8

    def __post_init__(self) -> None:
        if not self.tables:
            raise InputError("TablePrior needs at least one (X, y) table")
        clean = []
        for k, (X, y) in enumerate(self.tables):
            X = as_candidate_array(X, self.pad_to)
            y = np.asarray(y, dtype=np.float64).reshape(-1)
            if len(y) != len(X):
                raise InputError(f"table {k}: X has {len(X)} rows but y has {len(y)} values")
            if not np.all(np.isfinite(y)):
                raise InputError(f"table {k}: y contains NaN or inf (rows {np.nonzero(~np.isfinite(y))[0][:5].tolist()})")
            if len(X) < 2:
                raise InputError(f"table {k}: needs at least 2 rows, got {len(X)}")
            clean.append((to_unit_cube(X), y))
        self.tables = clean
        self.min_rows = min(len(X) for X, _ in clean)

    def __call__(self, batch_size: int, n: int, gen: torch.Generator) -> TaskBatch:
        n = min(n, self.min_rows)
        B, D = batch_size, self.pad_to
        x = torch.zeros(B, n, D)
        f = torch.zeros(B, n)
        d = torch.zeros(B, dtype=torch.long)
        which = torch.randint(0, len(self.tables), (B,), generator=gen)
        for b in range(B):
            X, y = self.tables[int(which[b])]
            rows = torch.randperm(len(X), generator=gen)[:n].numpy()
            x[b, :, : X.shape[1]] = torch.as_tensor(X[rows], dtype=torch.float32)
            f[b] = torch.as_tensor(y[rows], dtype=torch.float32)
            d[b] = X.shape[1]
        zeros = torch.zeros(B, dtype=torch.float64)
        return TaskBatch(x=x, f=f, y=f.clone(), d=d, lengthscale=torch.full((B, D), float("nan"), dtype=torch.float64),
                         outputscale=zeros, noise_std=zeros, kernel=torch.full((B,), -1, dtype=torch.long),
                         exact=torch.zeros(B, dtype=torch.bool))


def load_tables(path: str) -> list:
    """Read tables from an ``.npz`` with arrays ``X_0, y_0, X_1, y_1, ...`` (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        out, k = [], 0
        while f"X_{k}" in keys:
            if f"y_{k}" not in keys:
                raise InputError(f"{path}: X_{k} has no matching y_{k}")
            out.append((z[f"X_{k}"], z[f"y_{k}"]))
            k += 1
    if not out:
        raise InputError(f"{path}: no tables found (expected arrays X_0, y_0, X_1, y_1, ...)")
    return out
