"""Logged trajectories: what a logging policy evaluated, in order, with its probabilities.

Their training batches are made by :func:`icee_bo.data.logged_batches`.

A logged trajectory is a candidate pool, the indices evaluated in order, their values
and, ideally, the probability with which the logging policy chose each one. The sparse
(paper's) objective weights each step by ``U(a)/π(a)`` (:func:`icee_bo.labels.importance_weights`),
so the learned policy does not inherit the logging policy's preferences.

Missing probabilities: the step is treated as if the action had been drawn uniformly
(weight 1), which is the unweighted, ICEE-biased objective for that trajectory; a
``UserWarning`` says so.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch

from icee_bo.candidates import as_candidate_array, to_unit_cube
from icee_bo.errors import InputError

__all__ = ["LoggedTrajectory", "validate_logs", "load_logs", "save_logs"]


@dataclass
class LoggedTrajectory:
    """One logged run.

    Attributes:
        candidates: ``(N, d)`` the pool.
        index: ``(T,)`` evaluated indices, in order, distinct.
        y: ``(T,)`` observed values (lower is better).
        prob: ``(T,)`` probability the logging policy gave each choice, in (0, 1]; or None.
    """

    candidates: np.ndarray
    index: np.ndarray
    y: np.ndarray
    prob: np.ndarray | None = None


def validate_logs(logs: list[LoggedTrajectory], d_max: int = 8) -> list[LoggedTrajectory]:
    """Check and normalise logs (candidates to the unit cube).

    Raises:
        ValueError: naming the trajectory and row that is wrong (lengths that do not
            match, probabilities outside (0, 1], repeated or out-of-range indices,
            non-finite values).
    """
    if not logs:
        raise InputError("no logged trajectories given")
    out, missing = [], 0
    for k, tr in enumerate(logs):
        X = as_candidate_array(tr.candidates, d_max)
        idx = np.asarray(tr.index)
        y = np.asarray(tr.y, dtype=np.float64)
        if idx.ndim != 1 or y.ndim != 1 or len(idx) != len(y):
            raise InputError(f"trajectory {k}: index has shape {idx.shape} but y has shape {y.shape}; they must match")
        if len(idx) < 2:
            raise InputError(f"trajectory {k}: needs at least 2 evaluations, got {len(idx)}")
        if not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"trajectory {k}: index must be integers, got dtype {idx.dtype}")
        for r, i in enumerate(idx):
            if not 0 <= i < len(X):
                raise InputError(f"trajectory {k}, row {r}: index {int(i)} is outside the pool [0, {len(X) - 1}]")
        seen = {}
        for r, i in enumerate(idx.tolist()):
            if i in seen:
                raise InputError(f"trajectory {k}, row {r}: index {i} repeats row {seen[i]}")
            seen[i] = r
        bad = np.nonzero(~np.isfinite(y))[0]
        if len(bad):
            raise InputError(f"trajectory {k}, row {int(bad[0])}: value {y[bad[0]]} is not finite")
        prob = None
        if tr.prob is None:
            missing += 1
        else:
            prob = np.asarray(tr.prob, dtype=np.float64)
            if prob.shape != y.shape:
                raise InputError(f"trajectory {k}: prob has shape {prob.shape} but y has shape {y.shape}; they must match")
            bad = np.nonzero(~((prob > 0) & (prob <= 1)))[0]
            if len(bad):
                raise InputError(f"trajectory {k}, row {int(bad[0])}: probability {prob[bad[0]]} is outside (0, 1]")
        out.append(LoggedTrajectory(to_unit_cube(X), idx.astype(np.int64), y, prob))
    if missing:
        warnings.warn(f"{missing} of {len(logs)} trajectories have no recorded probabilities; their steps get "
                      "weight 1 (as if chosen uniformly), i.e. the unweighted, ICEE-biased objective", UserWarning)
    return out


def save_logs(path: str, logs: list[LoggedTrajectory]) -> None:
    """Write logs to ``.npz`` (``candidates_k``, ``index_k``, ``y_k``, optional ``prob_k``)."""
    arrays = {}
    for k, tr in enumerate(logs):
        arrays[f"candidates_{k}"], arrays[f"index_{k}"], arrays[f"y_{k}"] = tr.candidates, tr.index, tr.y
        if tr.prob is not None:
            arrays[f"prob_{k}"] = tr.prob
    np.savez(path, **arrays)


def load_logs(path: str, d_max: int = 8) -> list[LoggedTrajectory]:
    """Read and validate logs written by :func:`save_logs` (no pickles)."""
    with np.load(path, allow_pickle=False) as z:
        logs, k = [], 0
        while f"candidates_{k}" in z.files:
            logs.append(LoggedTrajectory(z[f"candidates_{k}"], z[f"index_{k}"], z[f"y_{k}"],
                                         z[f"prob_{k}"] if f"prob_{k}" in z.files else None))
            k += 1
    return validate_logs(logs, d_max)
