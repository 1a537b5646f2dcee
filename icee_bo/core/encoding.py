"""The one candidate encoding: column kinds, the log rule, codes or one-hot, the unit cube.

:class:`CandidateEncoder` turns candidates (an array or a pandas DataFrame) into the numeric
``(N, d)`` matrix a proposer sees, and describes how (its ``spec``, saved in campaign files).
``minimize``, :class:`~icee_bo.Campaign` and the BoTorch adapter
(:class:`~icee_bo.baselines.ICEEAcquisition`) all encode through it, with the same defaults
(:data:`LOG_DEFAULT`), so the same candidates give the same proposals whichever way they are
passed.
"""

from __future__ import annotations

import numpy as np

from icee_bo.candidates import as_candidate_array, check_exact_integers, is_log_scaled, to_unit_cube
from icee_bo.errors import InputError

__all__ = ["CandidateEncoder", "encode_candidates", "LOG_DEFAULT", "py_scalar"]

LOG_DEFAULT = "auto"  # the one default of every encoder: log-scale the columns is_log_scaled picks


def py_scalar(v):
    """A numpy scalar as the Python scalar it holds (so ``int`` columns come back as ``int``)."""
    return v.item() if isinstance(v, np.generic) else v


def _pandas():
    try:
        import pandas as pd
    except ImportError:  # pandas is optional: without it there are no DataFrames to encode
        return None
    return pd


def _frame_column(pd, name, s) -> tuple[tuple, np.ndarray]:
    """One DataFrame column: ``(kind, levels, ordered)`` and its values (float64, or objects for categories)."""
    kind = s.dtype.kind
    if kind in "iub" and s.isna().any():  # nullable Int64 / boolean columns
        raise InputError(f"Column {name!r} has missing values")
    if kind in "iu":
        check_exact_integers(s.to_numpy(), f"Column {name!r}")
    if isinstance(s.dtype, pd.CategoricalDtype):
        vals = s.astype(object)
        if vals.isna().any():
            raise InputError(f"Column {name!r} has missing values")
        return ("categorical", [py_scalar(c) for c in s.cat.categories], bool(s.cat.ordered)), vals.to_numpy()
    if kind in "OSU" or pd.api.types.is_string_dtype(s.dtype):
        vals = s.astype(object)
        if not all(isinstance(v, str) for v in vals):
            bad = next(v for v in vals if not isinstance(v, str))
            raise InputError(f"Column {name!r} mixes strings with {type(bad).__name__} values ({bad!r}); "
                             "expected numbers, booleans or strings only")
        return ("categorical", sorted(set(vals)), False), vals.to_numpy()
    kinds = {"b": "bool", "i": "integer", "u": "integer", "f": "float"}
    if kind not in kinds:
        raise InputError(f"Column {name!r} has unsupported dtype {s.dtype}; expected float, integer, bool, "
                         "string or categorical columns")
    return (kinds[kind], None, False), s.to_numpy(dtype=np.float64)


def _read_columns(candidates) -> tuple[bool, list, list, list, list]:
    """``(frame, names, kinds, values, dtypes)`` of the candidates' columns."""
    pd = _pandas()
    if pd is None or not isinstance(candidates, pd.DataFrame):
        X = as_candidate_array(candidates)
        d = X.shape[1]
        return False, list(range(d)), [("float", None, False)] * d, [X[:, j] for j in range(d)], []
    df = candidates
    if df.shape[0] == 0 or df.shape[1] == 0:
        raise InputError(f"candidates must be non-empty, got a DataFrame of shape {df.shape}")
    if len(set(df.columns)) != len(df.columns):
        raise InputError(f"DataFrame column names must be unique, got {list(df.columns)}")
    names, kinds, values = [], [], []
    for name in df.columns:
        kind, vals = _frame_column(pd, name, df[name])
        names.append(py_scalar(name))
        kinds.append(kind)
        values.append(vals)
    return True, names, kinds, values, [str(df[c].dtype) for c in df.columns]


def _logged(log, names, kinds, values) -> set[int]:
    """Positions of the columns encoded by ``log10``."""
    numeric = [j for j, (k, _, _) in enumerate(kinds) if k in ("float", "integer")]
    if log == "auto":
        return {j for j in numeric if np.isfinite(values[j]).all() and is_log_scaled(values[j])}
    if log is None:
        return set()
    out = set()
    for c in list(log):
        if c not in names:
            raise InputError(f"log column {c!r} is not a column; columns are {names}")
        j = names.index(c)
        if j not in numeric:
            raise InputError(f"log column {c!r} is not numeric")
        if not (values[j] > 0).all():
            raise InputError(f"log column {c!r} has values <= 0 (min {np.min(values[j])}), which have no logarithm")
        out.add(j)
    return out


def _labelled(categorical, log, names, kinds, logged: set[int]) -> set[int]:
    """Positions of the numeric columns named in ``categorical`` (removed from ``logged``)."""
    out = set()
    for c in list(categorical or []):
        if c not in names:
            raise InputError(f"categorical column {c!r} is not a column; columns are {names}")
        j = names.index(c)
        if kinds[j][0] == "categorical":
            continue  # already categorical
        if j in logged and log != "auto":
            raise InputError(f"column {c!r} cannot be both log-scaled and categorical")
        logged.discard(j)
        out.add(j)
    return out


def _encode_column(values, kind, levels, ordered, logged: bool, labelled: bool, codes: bool):
    """One column's block ``(N, k)`` and its categorical flags (k of them)."""
    if kind == "categorical":
        if codes:
            code = np.full(len(values), np.nan)
            for k, lv in enumerate(levels):
                code[values == lv] = k
            return code[:, None], [not ordered]
        block = np.stack([(values == lv).astype(np.float64) for lv in levels], 1)
        return block, [False] * block.shape[1]
    if labelled:
        if codes:  # the distinct values' positions: a code per level
            return np.unique(values, return_inverse=True)[1].astype(np.float64)[:, None], [True]
        return values[:, None], [False]
    return (np.log10(values) if logged else values)[:, None], [False]


def encode_candidates(candidates, log=LOG_DEFAULT, categorical=None, codes: bool = False) -> tuple[np.ndarray, dict]:
    """Numeric ``(N, d)`` encoding of candidates, and the description needed to decode them.

    Columns: floats as they are, integers as ordinal values, booleans as 0/1. Unordered
    categories (string columns, unordered pandas categoricals, and the numeric columns named in
    ``categorical``) are, with ``codes=True`` (a model with categorical inputs), one column of
    level codes ``0..L-1`` flagged categorical (``spec["cat"]``), compared by match/mismatch;
    otherwise string and categorical columns are one-hot (one column per level) and the named
    numeric columns stay as they are. Ordered pandas categoricals are ordinal codes with
    ``codes=True``, else one-hot. Levels follow a categorical's own order, else sorted.
    Log-scaled columns are encoded by ``log10``.

    Args:
        candidates: ``(N, d)`` array-like or a pandas DataFrame.
        log: ``"auto"`` (the default, :data:`LOG_DEFAULT`: log-scale each numeric column whose
            positive values span more than a decade on a log-spaced grid,
            :func:`~icee_bo.candidates.is_log_scaled`), None (none), or a list of column names
            (DataFrames) or positions (arrays).
        categorical: names (DataFrames) or positions (arrays) of numeric columns whose values
            are unordered labels, or None.
        codes: encode categories as flagged code columns (see above).

    Raises:
        InputError: a column of another type (dates, complex numbers, mixed objects), or a
            log-scaled column with values <= 0, or an unknown log or categorical column, or a
            column that is both.
    """
    frame, names, kinds, values, dtypes = _read_columns(candidates)
    logged = _logged(log, names, kinds, values)
    labelled = _labelled(categorical, log, names, kinds, logged)
    cols, spec, cat = [], [], []
    for j, (kind, levels, ordered) in enumerate(kinds):
        entry = {"name": names[j], "kind": kind, "log": j in logged}
        if frame:
            entry["dtype"] = dtypes[j]  # restored on load: rows come back as they went in
        if kind == "categorical":
            entry.update(levels=levels, ordered=ordered)
        elif j in labelled:
            entry["categorical"] = True
        block, flags = _encode_column(values[j], kind, levels, ordered, j in logged, j in labelled, codes)
        cols.append(block)
        cat += flags
        spec.append(entry)
    X = as_candidate_array(np.concatenate(cols, 1))
    return X, {"kind": "dataframe" if frame else "array", "codes": bool(codes), "columns": spec, "cat": cat,
               "index": [py_scalar(v) for v in candidates.index] if frame else None}


class CandidateEncoder:
    """The encoded candidates (see :func:`encode_candidates`) and their unit cube.

    Args:
        candidates, log, categorical, codes: as :func:`encode_candidates`.

    Attributes:
        X: ``(N, d)`` the encoded candidates; unit: the same scaled to ``[0, 1]`` by their bounds
        (what proposers see); cat: ``(d,)`` bool categorical flags; spec: the column spec
        (saved in campaign files).

    Example:
        >>> import numpy as np
        >>> enc = CandidateEncoder(np.array([[1e-4, 0.0], [1e-3, 1.0], [1e-2, 2.0], [1e-1, 3.0]]))
        >>> enc.log_columns
        [0]
        >>> enc.encode_rows(np.array([[1e-3, 3.0]])).round(3).tolist()
        [[0.333, 1.0]]
    """

    def __init__(self, candidates, log=LOG_DEFAULT, categorical=None, codes: bool = False):
        self.X, self.spec = encode_candidates(candidates, log, categorical, codes)
        self.cat = np.asarray(self.spec["cat"], dtype=bool)
        self.unit = to_unit_cube(self.X)
        # array candidates as given, for encode_rows (categorical codes are positions among their values)
        self._raw = as_candidate_array(candidates) if self.spec["kind"] == "array" else None

    @property
    def n(self) -> int:
        return self.X.shape[0]

    @property
    def log_columns(self) -> list:
        """Names (DataFrames) or positions (arrays) of the columns encoded on a log scale."""
        return [c["name"] for c in self.spec["columns"] if c["log"]]

    @property
    def categorical_columns(self) -> list:
        """Names or positions of the numeric columns encoded as unordered labels."""
        return [c["name"] for c in self.spec["columns"] if c.get("categorical")]

    def encode_rows(self, rows) -> np.ndarray:
        """Rows of array candidates (original units, any rows, not only candidates) encoded as the
        candidates were, in the candidates' unit cube: ``(m, d)``.

        Raises:
            InputError: DataFrame candidates, a width other than the candidates', or a value of a
                categorical column that no candidate has.
        """
        if self.spec["kind"] != "array":
            raise InputError("encode_rows takes rows of array candidates; DataFrame candidates are encoded whole")
        R = np.asarray(rows, dtype=np.float64)
        if R.ndim != 2 or R.shape[1] != self.X.shape[1]:
            raise InputError(f"rows have shape {R.shape}, the candidate set d={self.X.shape[1]}")
        out = R.copy()
        for j, col in enumerate(self.spec["columns"]):
            if col["log"]:
                out[:, j] = np.log10(R[:, j])
            elif col.get("categorical") and self.spec["codes"]:
                out[:, j] = self._codes(R[:, j], j)
        return to_unit_cube(out, reference=self.X)

    def _codes(self, values: np.ndarray, j: int) -> np.ndarray:
        # the codes are the positions of the values among the column's distinct values
        levels = np.unique(self._raw[:, j])
        pos = np.searchsorted(levels, values).clip(0, len(levels) - 1)
        if not np.array_equal(levels[pos], values):
            raise InputError(f"column {j} is categorical, and {values[levels[pos] != values][:3].tolist()} "
                             "are not among its levels")
        return pos.astype(np.float64)
