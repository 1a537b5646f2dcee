"""Validation and unit-cube normalisation of a candidate set."""

from __future__ import annotations

import hashlib

import numpy as np

from icee_bo.core.params import is_int
from icee_bo.errors import InputError

__all__ = ["as_candidate_array", "as_index_list", "check_exact_integers", "to_unit_cube", "fingerprint", "to_minimized", "is_log_scaled"]


def as_candidate_array(candidates, d_max: int | None = None) -> np.ndarray:
    """Check and convert candidates to a float64 ``(N, d)`` array.

    Args:
        candidates: ``(N, d)`` array-like: numpy, torch or nested lists.
        d_max: largest allowed d (the model's), or None.

    Raises:
        ValueError: empty, not 2-D, non-numeric, NaN/inf, or ``d > d_max``.
    """
    if hasattr(candidates, "detach"):  # torch tensor
        t = candidates.detach().cpu()
        if t.is_complex():
            raise InputError(f"candidates must be real numbers, got a complex tensor ({t.dtype})")
        # bfloat16 and other float types numpy cannot hold: float64 holds them exactly
        candidates = (t.double() if t.is_floating_point() else t).numpy()
    try:
        A = np.asarray(candidates)
        if A.dtype.kind == "c" or (A.dtype.kind == "O" and any(isinstance(v, complex) for v in A.flat)):
            raise InputError(f"candidates must be real numbers, got complex values ({A.dtype}); "
                             "pass the real and imaginary parts as separate columns")
        check_exact_integers(A, "candidates")
        X = np.asarray(A, dtype=np.float64)
    except (TypeError, ValueError) as e:
        if isinstance(e, InputError):
            raise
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


MAX_EXACT_INT = 2**53  # the largest magnitude below which float64 holds every integer exactly


def check_exact_integers(values, what: str) -> None:
    """Refuse integers that float64 cannot hold exactly (beyond 2^53): distinct values would merge.

    Raises:
        InputError: naming ``what`` and the largest magnitude found.
    """
    A = np.asarray(values)
    if A.size == 0:
        return
    if A.dtype.kind in "iu":
        big = max(abs(int(A.max())), abs(int(A.min())))
    elif A.dtype.kind == "O":
        big = max((abs(v) for v in A.flat if is_int(v)), default=0)
    else:
        return
    if big > MAX_EXACT_INT:
        raise InputError(f"{what} hold integers up to {big}, beyond 2^53 = {MAX_EXACT_INT}, which float64 cannot "
                         "represent exactly (distinct values would merge); encode them as strings or rescale them")


def as_index_list(values, what: str) -> list:
    """``values`` (a list, tuple, range or 1-D array of indices) as a list; a scalar, a string or
    a mapping is refused, so that ``enqueue(5)`` says what is wrong.

    Raises:
        InputError: naming ``what``.
    """
    if isinstance(values, (str, bytes, dict)) or (hasattr(values, "__array__") and np.ndim(values) != 1):
        raise InputError(f"{what} must be a list of candidate indices, got {values!r}")
    try:
        return list(values)
    except TypeError:
        raise InputError(f"{what} must be a list of candidate indices, got {values!r}") from None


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
