"""A campaign's trials as a table, a CSV file or a convergence plot (pandas / matplotlib needed)."""

from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np

from icee_bo.core.trials import Trial, TrialState, mean_of
from icee_bo.errors import InputError

__all__ = ["TRIAL_PREFIX", "trials_dataframe", "write_csv", "best_so_far", "plot_trials"]

TRIAL_PREFIX = "trial_"  # the export's own columns, kept apart from the candidates' columns
OWN_COLUMNS = ("position", "label", "value", "replicates", "status", "asked_at", "told_at")


def trials_dataframe(trials: list[Trial], row: Callable[[int], Any], labels: list | None, columns: list | None):
    """One row per trial, in order: the candidate's columns (its ``row``: a dict for DataFrame
    candidates, else an array shown as ``x0``, ``x1``, ...), then the export's own ``trial_``
    columns (see :meth:`~icee_bo.Campaign.to_dataframe`).

    Args:
        labels: the candidates' index labels (DataFrames), else None; columns: their column names.

    Raises:
        InputError: a candidate column is itself named like one of the ``trial_`` columns.
    """
    import pandas as pd  # optional: only the export needs it

    own = [f"{TRIAL_PREFIX}{c}" for c in OWN_COLUMNS]
    clash = [c for c in columns or [] if c in own]
    if clash:
        raise InputError(f"candidate columns {clash} have the names of the export's own columns; rename them")
    rows, counts = [], {}
    for t in trials:
        i = t.index
        if t.state is TrialState.COMPLETE:
            counts[i] = counts.get(i, 0) + 1
        x = row(i)
        cols = x if isinstance(x, dict) else {f"x{j}": float(v) for j, v in enumerate(x)}
        mine = {"position": i, **({"label": labels[i]} if labels is not None else {}), "value": t.value,
                "replicates": counts.get(i, 0), "status": t.state.value, "asked_at": t.asked_at,
                "told_at": t.told_at}
        rows.append({**cols, **{TRIAL_PREFIX + k: v for k, v in mine.items()}})
    out = pd.DataFrame(rows)
    for c in (TRIAL_PREFIX + "asked_at", TRIAL_PREFIX + "told_at"):
        if c in out:
            out[c] = pd.to_datetime(out[c], unit="s", utc=True)
    return out


def write_csv(frame, path: str | os.PathLike) -> None:
    """``frame`` as CSV (no index column).

    Raises:
        InputError: the path cannot be written.
    """
    try:
        frame.to_csv(path, index=False)
    except OSError as e:
        raise InputError(f"cannot write {path}: {e.strerror or e}") from None


def best_so_far(told: list[Trial], maximize: bool) -> np.ndarray:
    """After each tell, the best mean value (replicates averaged), as ``Campaign.best`` would say then."""
    sums: dict[int, list[float]] = {}
    means: dict[int, float] = {}
    out, best_i = [], None
    sign = -1.0 if maximize else 1.0
    for t in told:
        i = t.index
        sums.setdefault(i, []).append(t.value)
        means[i] = mean_of(sums[i])
        if best_i is None or sign * means[i] < sign * means[best_i]:
            best_i = i
        elif i == best_i:  # a replicate made the incumbent worse: look again (first-tell order breaks ties)
            best_i = min(means, key=lambda j: sign * means[j])
        out.append(means[best_i])
    return np.array(out)


def plot_trials(told: list[Trial], maximize: bool, ax=None):
    """Convergence plot: the best value so far against evaluations, with every told value.

    Returns:
        The matplotlib ``Axes``.

    Raises:
        InputError: nothing has been told.
    """
    import matplotlib.pyplot as plt  # optional: only the plot needs it

    if ax is None:
        ax = plt.subplots(figsize=(6, 4))[1]
    if not told:
        raise InputError("nothing has been told yet, so there is nothing to plot")
    vals = np.array([t.value for t in told], dtype=float)
    k = np.arange(1, len(vals) + 1)
    ax.scatter(k, vals, s=12, color="0.6", label="told values")
    ax.step(k, best_so_far(told, maximize), where="post", color="C0", label="best so far")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("value (higher is better)" if maximize else "value (lower is better)")
    ax.legend()
    return ax
