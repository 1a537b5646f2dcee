"""Validation and unit-cube normalisation of a candidate set."""

from __future__ import annotations

import hashlib

import numpy as np
from icee_bo.errors import InputError

__all__ = ["as_candidate_array", "to_unit_cube", "fingerprint", "to_minimized", "is_log_scaled"]


def as_candidate_array(candidates, d_max: int | None = None) -> np.ndarray:
    """Check and convert candidates to a float64 ``(N, d)`` array.

    Args:
        candidates: ``(N, d)`` array-like: numpy, torch or nested lists.
        d_max: largest allowed d (the model's), or None.

    Raises:
        ValueError: empty, not 2-D, non-numeric, NaN/inf, or ``d > d_max``.
    """
    if hasattr(candidates, "detach"):  # torch tensor
        candidates = candidates.detach().cpu().numpy()
    try:
        X = np.asarray(candidates, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"candidates must be a numeric (N, d) array-like; could not convert: {e}") from None
    if X.ndim != 2:
        raise InputError(f"candidates must be a 2-D (N, d) array, got {X.ndim} dimensions with {X.shape=}")
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise InputError(f"candidates must be non-empty, got {X.shape=}")
    bad = ~np.isfinite(X)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])[:5].tolist()
        raise InputError(f"candidates contain NaN or inf (rows {rows})")
    if d_max is not None and X.shape[1] > d_max:
        raise InputError(f"candidates have d={X.shape[1]} columns, but the model supports at most d_max={d_max}")
    return X


def to_unit_cube(X: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Scale each column to [0, 1] by the bounds of ``reference`` (default ``X`` itself);
    columns constant in the reference map to 0.5.

    Args:
        X: ``(M, d)`` rows to scale; reference: ``(N, d)`` the candidate set that fixes the bounds.
    """
    ref = X if reference is None else reference
    lo, hi = ref.min(0), ref.max(0)
    # halved so that bounds near ±1.8e308 cannot overflow the span
    span = hi / 2 - lo / 2
    out = np.full(X.shape, 0.5, dtype=np.float64)
    ok = span > 0
    out[:, ok] = (X[:, ok] / 2 - lo[ok] / 2) / span[ok]
    return out


def is_log_scaled(values) -> bool:
    """The one rule for "this parameter lives on a log scale".

    True when the distinct values are positive, span more than a decade, and sit on a
    log-spaced grid: their median is closer (in log terms) to the geometric than to the
    arithmetic midpoint of their range. ``[1e-4, 1e-3, 1e-2, 1e-1]`` is log-scaled; uniform
    draws in ``(0, 1]`` or ``[16, 32, 64, 128]`` are not.
    """
    v = np.unique(np.asarray(values, dtype=np.float64))
    if len(v) < 3 or not np.isfinite(v).all() or v[0] <= 0 or v[-1] / v[0] <= 10:
        return False
    med, geo, ari = np.median(v), np.sqrt(v[0] * v[-1]), (v[0] + v[-1]) / 2
    return bool(abs(np.log(med / geo)) < abs(np.log(med / ari)))


def to_minimized(values, maximize: bool):
    """The package's one sign rule: values as the (minimising) methods see them.

    ``-values`` when maximising, else ``values`` unchanged (numbers or arrays).
    """
    return -values if maximize else values


def fingerprint(X: np.ndarray) -> str:
    """SHA-256 of the candidate array's shape and float64 bytes."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    h = hashlib.sha256(str(X.shape).encode())
    h.update(X.tobytes())
    return h.hexdigest()
