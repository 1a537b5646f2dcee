"""Declared parameter constraints, checked once at the public boundary.

``is_int`` is the package's one "an integer, not a bool" rule; :func:`check_int` and
:func:`check_real` raise an :class:`~icee_bo.errors.InputError` that names the parameter and
its allowed range.
"""

from __future__ import annotations

import math

import numpy as np

from icee_bo.errors import InputError

__all__ = ["is_int", "is_real", "json_scalar", "check_int", "check_real", "check_bool"]


def is_int(v) -> bool:
    """An integer (Python or numpy), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def is_real(v) -> bool:
    """A real number (int or float, Python or numpy), not a bool or a string."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def json_scalar(v) -> bool:
    """Whether ``v`` comes back from JSON as itself (so as a label, a name, a level or a setting)."""
    return v is None or isinstance(v, (str, bool, int)) or (isinstance(v, float) and math.isfinite(v))


def _range(lo, hi) -> str:
    if hi is None:
        return "a non-negative integer" if lo == 0 else "a positive integer" if lo == 1 else f"an integer >= {lo}"
    return f"an integer in [{lo}, {hi}]"


def check_int(v, name: str, lo: int | None = None, hi: int | None = None, what: str | None = None,
              none_ok: bool = False) -> int | None:
    """``v`` as an ``int`` if it is an integer in ``[lo, hi]`` (None allowed with ``none_ok``).

    Raises:
        InputError: "``name`` must be <what>, got ``v``" (``what`` defaults to the range).
    """
    if v is None and none_ok:
        return None
    if not is_int(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        what = what or _range(lo, hi) + (" or None" if none_ok else "")
        raise InputError(f"{name} must be {what}, got {v!r}")
    return int(v)


def check_real(v, name: str, positive: bool = False, none_ok: bool = False) -> float | None:
    """``v`` as a ``float``: finite, or with ``positive`` greater than 0 (``inf`` included); None
    allowed with ``none_ok``.

    Raises:
        InputError: naming ``name``.
    """
    if v is None and none_ok:
        return None
    if not is_real(v) or not (v > 0 if positive else math.isfinite(float(v))):
        what = "positive seconds (a number)" if positive else "a finite number"
        raise InputError(f"{name} must be {what}, got {v!r}")
    return float(v)


def check_bool(v, name: str) -> bool:
    """``v`` if it is a bool (Python or numpy): ``"false"`` or ``0`` is refused, not read as a flag."""
    if not isinstance(v, (bool, np.bool_)):
        raise InputError(f"{name} must be True or False, got {v!r}")
    return bool(v)
