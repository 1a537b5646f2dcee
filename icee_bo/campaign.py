"""Ask/tell campaigns for experiments that run outside Python.

A :class:`Campaign` owns a candidate set, its trials (asked, told, failed), its random
stream and its proposer's per-candidate-set state (``Proposer.prepare``'s return value).
``Optimizer.minimize`` is a loop of ``ask`` and ``tell`` on a campaign, so there is one
decision loop, and the maximisation sign is converted in one place
(:func:`~icee_bo.candidates.to_minimized`, here).

Campaign files are JSON, validated against one schema (:data:`CAMPAIGN_SCHEMA`) on load,
written atomically under a lock, and carry a revision: a save refuses to overwrite a
revision it did not load, so two processes or two objects cannot silently drop each
other's tells.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import stat
import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from icee_bo.candidates import (as_candidate_array, as_index_list, check_exact_integers, fingerprint, is_log_scaled,
                                 to_minimized, to_unit_cube)
from icee_bo.decision import _is_int
from icee_bo.errors import CampaignFileError, DecisionError, InputError

__all__ = ["Campaign", "Asked", "Best", "encode_candidates", "CAMPAIGN_SCHEMA"]

FILE_FORMAT = "icee-bo-campaign"
FILE_VERSION = 3  # 3: the column spec (names, kinds, dtypes, levels, flags, index labels) is hashed
STATUSES = ("pending", "told", "failed")
TRIAL_PREFIX = "trial_"  # the export's own columns (to_dataframe), kept apart from the candidates' columns

_index = {"type": "integer", "minimum": 0}
_time = {"type": ["number", "null"]}
CAMPAIGN_SCHEMA: dict = {
    "type": "object",
    "required": ["format", "version", "revision", "fingerprint", "spec_sha256", "n", "maximize", "seed", "n_init",
                 "trials", "rng_state", "candidates", "settings"],
    "properties": {
        "format": {"const": FILE_FORMAT},
        "version": {"type": "integer", "const": FILE_VERSION},
        "revision": {"type": "integer", "minimum": 0},
        "fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "spec_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "n": {"type": "integer", "minimum": 1},
        "maximize": {"type": "boolean"},
        "seed": {"type": ["integer", "null"], "minimum": 0},
        "n_init": {"type": "integer", "minimum": 1},
        "trials": {"type": "array", "items": {
            "type": "object", "required": ["index", "status", "value", "asked_at", "told_at"],
            "additionalProperties": False,
            "properties": {"index": _index, "status": {"enum": list(STATUSES)}, "value": {"type": ["number", "null"]},
                           "asked_at": _time, "told_at": _time}}},
        "queue": {"type": "array", "items": _index, "uniqueItems": True},
        "rng_state": {"type": "object"},
        "candidates": {"type": "object", "required": ["kind", "data", "columns"], "properties": {
            "kind": {"enum": ["array", "dataframe"]},
            "codes": {"type": "boolean"},
            "data": {"type": "array", "items": {"type": "array"}},
            "index": {"type": ["array", "null"]},
            "columns": {"type": "array", "items": {
                "type": "object", "required": ["name", "kind", "log"],
                "properties": {"kind": {"enum": ["float", "integer", "bool", "categorical"]},
                               "log": {"type": "boolean"}, "levels": {"type": "array"}, "dtype": {"type": "string"},
                               "ordered": {"type": "boolean"}, "categorical": {"type": "boolean"}}}},
            "cat": {"type": "array", "items": {"type": "boolean"}}}},
        "settings": {"type": "object"},
    },
}


class Asked(list):
    """The positions returned by :meth:`Campaign.ask` (a list of int), with ``.rows``: the
    candidates in their original form, and ``.labels``: their DataFrame index labels
    (the positions themselves for array candidates)."""

    rows: Any = None
    labels: list | None = None


@dataclass(frozen=True)
class Best:
    """The best candidate so far: its position, original row and (mean) value."""

    index: int
    x: Any
    value: float


def _mean(values) -> float:
    """The mean of finite values, without overflow (two -1e308 tells average to -1e308, not -inf)."""
    with np.errstate(over="ignore"):
        m = float(np.mean(values))
    if math.isfinite(m):
        return m
    scale = max(abs(v) for v in values)
    return float(np.mean(np.asarray(values, dtype=np.float64) / scale)) * scale


def _py(v):
    """A numpy scalar as the Python scalar it holds (so ``int`` columns come back as ``int``)."""
    return v.item() if isinstance(v, np.generic) else v


def encode_candidates(candidates, log="auto", categorical=None, codes: bool = False) -> tuple[np.ndarray, dict]:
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
        log: ``"auto"`` (log-scale each numeric column whose positive values span more than
            a decade on a log-spaced grid, :func:`~icee_bo.candidates.is_log_scaled`), None
            (none), or a list of column names (DataFrames) or positions (arrays).
        categorical: names (DataFrames) or positions (arrays) of numeric columns whose values
            are unordered labels, or None.
        codes: encode categories as flagged code columns (see above).

    Raises:
        InputError: a column of another type (dates, complex numbers, mixed objects), or a
            log-scaled column with values <= 0, or an unknown log or categorical column, or a
            column that is both.
    """
    try:
        import pandas as pd
    except ImportError:  # pandas is optional
        pd = None
    frame = pd is not None and isinstance(candidates, pd.DataFrame)
    if not frame:
        X = as_candidate_array(candidates)
        names = list(range(X.shape[1]))
        kinds = [("float", None, False)] * X.shape[1]
        values = [X[:, j] for j in range(X.shape[1])]
    else:
        df = candidates
        if df.shape[0] == 0 or df.shape[1] == 0:
            raise InputError(f"candidates must be non-empty, got a DataFrame of shape {df.shape}")
        if len(set(df.columns)) != len(df.columns):
            raise InputError(f"DataFrame column names must be unique, got {list(df.columns)}")
        names, kinds, values, dtypes = [], [], [], []
        for name in df.columns:
            s = df[name]
            kind = s.dtype.kind
            names.append(_py(name))
            dtypes.append(str(s.dtype))
            if kind in "iub" and s.isna().any():  # nullable Int64 / boolean columns
                raise InputError(f"Column {name!r} has missing values")
            if kind in "iu":
                check_exact_integers(s.to_numpy(), f"Column {name!r}")
            if isinstance(s.dtype, pd.CategoricalDtype):
                vals = s.astype(object)
                if vals.isna().any():
                    raise InputError(f"Column {name!r} has missing values")
                kinds.append(("categorical", [_py(c) for c in s.cat.categories], bool(s.cat.ordered)))
                values.append(vals.to_numpy())
            elif kind in "OSU" or pd.api.types.is_string_dtype(s.dtype):
                vals = s.astype(object)
                if not all(isinstance(v, str) for v in vals):
                    bad = next(v for v in vals if not isinstance(v, str))
                    raise InputError(f"Column {name!r} mixes strings with {type(bad).__name__} values ({bad!r}); "
                                     "expected numbers, booleans or strings only")
                kinds.append(("categorical", sorted(set(vals)), False))
                values.append(vals.to_numpy())
            elif kind == "b":
                kinds.append(("bool", None, False))
                values.append(s.to_numpy(dtype=np.float64))
            elif kind in "iu":
                kinds.append(("integer", None, False))
                values.append(s.to_numpy(dtype=np.float64))
            elif kind == "f":
                kinds.append(("float", None, False))
                values.append(s.to_numpy(dtype=np.float64))
            else:
                raise InputError(f"Column {name!r} has unsupported dtype {s.dtype}; expected float, integer, bool, "
                                 "string or categorical columns")
    numeric = [j for j, (k, _, _) in enumerate(kinds) if k in ("float", "integer")]
    if log == "auto":
        logged = {j for j in numeric if np.isfinite(values[j]).all() and is_log_scaled(values[j])}
    elif log is None:
        logged = set()
    else:
        logged = set()
        for c in list(log):
            if c not in names:
                raise InputError(f"log column {c!r} is not a column; columns are {names}")
            j = names.index(c)
            if j not in numeric:
                raise InputError(f"log column {c!r} is not numeric")
            if not (values[j] > 0).all():
                raise InputError(f"log column {c!r} has values <= 0 (min {np.min(values[j])}), which have no logarithm")
            logged.add(j)
    labelled = set()
    for c in list(categorical or []):
        if c not in names:
            raise InputError(f"categorical column {c!r} is not a column; columns are {names}")
        j = names.index(c)
        if kinds[j][0] == "categorical":
            continue  # already categorical
        if j in logged and log != "auto":
            raise InputError(f"column {c!r} cannot be both log-scaled and categorical")
        logged.discard(j)
        labelled.add(j)
    cols, spec, cat = [], [], []
    for j, (kind, levels, ordered) in enumerate(kinds):
        entry = {"name": names[j], "kind": kind, "log": j in logged}
        if frame:
            entry["dtype"] = dtypes[j]  # restored on load: rows come back as they went in
        if kind == "categorical":
            entry.update(levels=levels, ordered=ordered)
            if codes:
                code = np.full(len(values[j]), np.nan)
                for k, lv in enumerate(levels):
                    code[values[j] == lv] = k
                cols.append(code[:, None])
                cat.append(not ordered)
            else:
                block = np.stack([(values[j] == lv).astype(np.float64) for lv in levels], 1)
                cols.append(block)
                cat += [False] * block.shape[1]
        elif j in labelled:
            entry["categorical"] = True
            if codes:  # the distinct values' positions: a code per level
                cols.append(np.unique(values[j], return_inverse=True)[1].astype(np.float64)[:, None])
            else:
                cols.append(values[j][:, None])
            cat.append(codes)
        else:
            cols.append((np.log10(values[j]) if j in logged else values[j])[:, None])
            cat.append(False)
        spec.append(entry)
    X = as_candidate_array(np.concatenate(cols, 1))
    return X, {"kind": "dataframe" if frame else "array", "codes": bool(codes), "columns": spec, "cat": cat,
               "index": [_py(v) for v in candidates.index] if frame else None}


def _optimizer_settings(opt) -> dict:
    """What :meth:`Campaign.load` needs to rebuild the optimiser, and to check it."""
    from icee_bo.checkpoints import model_digest

    out = {"name": getattr(opt, "name", type(opt).__name__), "class": type(opt).__name__}
    if hasattr(opt, "model") and hasattr(opt, "mode"):
        out.update(mode=opt.mode, batch=opt.batch, acquisition=opt.acquisition, model_sha256=model_digest(opt.model),
                   model_path=opt.model_path, shortlist=getattr(opt, "shortlist", None))
    return out


def _make_optimizer(settings: dict, where: str):
    from icee_bo import baselines
    from icee_bo.optimizer import Optimizer

    cls = settings.get("class")
    if cls == "Optimizer":
        opt = Optimizer(model=settings.get("model_path"), mode=settings.get("mode", "greedy"),
                        batch=settings.get("batch", "sample"), acquisition=settings.get("acquisition"),
                        shortlist=settings.get("shortlist"))
        from icee_bo.checkpoints import model_digest

        got = model_digest(opt.model)
        if got != settings.get("model_sha256"):
            raise CampaignFileError(f"{where}: settings.model_sha256 does not match the model at "
                                    f"{settings.get('model_path')!r} (it was replaced); pass optimizer= explicitly")
        return opt
    known = {"GPEI": baselines.GPEI, "GPPI": baselines.GPPI, "GPUCB": baselines.GPUCB,
             "GPThompson": baselines.GPThompson, "RandomSearch": baselines.RandomSearch}
    if cls not in known:
        raise CampaignFileError(f"{where}: settings.class {cls!r} cannot be rebuilt; pass optimizer= explicitly")
    return known[cls]()


class Campaign:
    """Ask/tell optimisation over a fixed candidate set.

    Methods take a candidate's *position* (0..N-1) unless ``by="label"`` is given, which
    takes a DataFrame's index label instead.

    Args:
        candidates: ``(N, d)`` array-like, or a pandas DataFrame (see :func:`encode_candidates`).
        maximize: maximise the told values instead of minimising them.
        seed: seed of the campaign's random stream (saved with the campaign).
        optimizer: a proposer (default ``Optimizer()``, the shipped ICEE model).
        n_init: points proposed at random before the first value is told.
        log: log-scaled columns: ``"auto"`` (default), None, or a list (see :func:`encode_candidates`).
        categorical: numeric columns (names or positions) whose values are unordered labels
            (string columns are categorical already); see :func:`encode_candidates`. An ICEE
            model with categorical inputs compares them by match/mismatch; other proposers see
            the values as given.

    Example:
        >>> import numpy as np
        >>> from icee_bo import Campaign
        >>> camp = Campaign(np.random.default_rng(0).random((100, 2)), seed=0)
        >>> batch = camp.ask(2)
        >>> camp.tell(batch[0], 0.5); camp.tell(batch[1], 0.2)
        >>> camp.best.value
        0.2
    """

    def __init__(self, candidates, maximize: bool = False, seed: int | None = 0, optimizer=None, n_init: int = 1,
                 log="auto", categorical=None):
        if seed is not None:
            if not _is_int(seed) or seed < 0:
                raise InputError(f"seed must be a non-negative integer or None, got {seed!r}")
            seed = int(seed)
        if not _is_int(n_init) or n_init < 1:
            raise InputError(f"n_init must be a positive integer, got {n_init!r}")
        if not isinstance(maximize, (bool, np.bool_)):
            raise InputError(f"maximize must be True or False, got {maximize!r}")
        if optimizer is None:
            from icee_bo.optimizer import Optimizer

            optimizer = Optimizer()
        self.X, self._spec = encode_candidates(candidates, log, categorical,
                                               codes=bool(getattr(optimizer, "categorical", False)))
        self.cat = np.asarray(self._spec["cat"], dtype=bool)
        self._frame = self._spec["kind"] == "dataframe"
        # rows in their original form, for results: a private copy, so that later edits of the
        # caller's frame or array change nothing here (arrays: read-only, so ``best.x`` is too)
        if self._frame:
            dup = candidates.index[candidates.index.duplicated()].unique()
            if len(dup):
                raise InputError(f"the DataFrame's index labels must be unique, but {[_py(v) for v in dup[:5]]} "
                                 "label more than one row (by='label' could not tell them apart); "
                                 "use df.reset_index(drop=True) or another unique index")
            self._rows = candidates.copy(deep=True)
        else:
            numeric = isinstance(candidates, np.ndarray) and candidates.ndim == 2 and candidates.dtype.kind in "biuf"
            self._rows = np.array(candidates) if numeric else as_candidate_array(candidates).copy()
            self._rows.setflags(write=False)
        self.candidates = self._rows
        d_max = getattr(optimizer, "d_max", None)
        if d_max is not None and self.X.shape[1] > d_max:
            raise InputError(f"candidates encode to d={self.X.shape[1]} columns, but the model supports at most d_max={d_max}")
        self.optimizer = optimizer
        self.maximize = bool(maximize)
        self.n_init = int(n_init)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._trials: list[dict] = []  # {"index", "status", "value", "asked_at", "told_at"}, in order
        self._queue: list[int] = []  # enqueued positions, asked before any proposal
        self._fingerprint = fingerprint(self.X)
        self._state = None  # the proposer's state for this candidate set, made at the first proposal
        self._revision: int | None = None  # the file revision this object loaded or last saved
        self._labels = list(self._spec["index"]) if self._frame else None
        self._label_pos = {lab: p for p, lab in enumerate(self._labels)} if self._frame else None

    # -- state -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of candidates."""
        return self.X.shape[0]

    @property
    def log_columns(self) -> list:
        """Names (DataFrames) or positions (arrays) of the columns encoded on a log scale."""
        return [c["name"] for c in self._spec["columns"] if c["log"]]

    def _with(self, status: str) -> list[int]:
        return [t["index"] for t in self._trials if t["status"] == status]

    @property
    def pending(self) -> list[int]:
        """Positions asked and not yet told, failed or released."""
        return self._with("pending")

    @property
    def failed(self) -> list[int]:
        """Positions marked failed: never proposed again, never counted as a value."""
        return self._with("failed")

    @property
    def history(self) -> list[dict]:
        """Every tell in order: ``{"index", "x", "value"}`` (``x`` in the original form)."""
        return [{"index": t["index"], "x": self.row(t["index"]), "value": t["value"]}
                for t in self._trials if t["status"] == "told"]

    def row(self, i: int):
        """Candidate at position ``i`` in its original form: a dict of Python scalars (ints
        stay ints) for a DataFrame, else an array row."""
        if self._frame:
            return {c: _py(self._rows[c].iat[int(i)]) for c in self._rows.columns}
        return self._rows[int(i)]

    def _means(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique told positions (first-tell order) and the mean of their values."""
        sums: dict[int, list[float]] = {}
        for t in self._trials:
            if t["status"] == "told":
                sums.setdefault(t["index"], []).append(t["value"])
        idx = np.array(list(sums), dtype=np.int64)
        return idx, np.array([_mean(v) for v in sums.values()])

    @property
    def best(self) -> Best | None:
        """Best candidate by mean told value, or None before the first tell."""
        idx, mean = self._means()
        if len(idx) == 0:
            return None
        k = int(np.argmin(to_minimized(mean, self.maximize)))
        return Best(index=int(idx[k]), x=self.row(int(idx[k])), value=float(mean[k]))

    def __repr__(self) -> str:
        best = self.best
        b = "none yet" if best is None else f"{best.value:.6g} at {best.index}"
        return (f"Campaign(n={self.n}, d={self.X.shape[1]}, {'maximize' if self.maximize else 'minimize'}, "
                f"told={len(self._means()[0])}, pending={len(self.pending)}, failed={len(self.failed)}, best={b}, "
                f"optimizer={getattr(self.optimizer, 'name', type(self.optimizer).__name__)})")

    # -- positions and labels --------------------------------------------------------
    def _position(self, index, by: str | None = None) -> int:
        """The position of a candidate given by position (``by`` None or "position") or label."""
        if by == "label":
            if not self._frame:
                raise InputError("by='label' needs DataFrame candidates; array candidates have positions only "
                                 "(pass the position itself)")
            try:
                return self._label_pos[_py(index)]
            except (KeyError, TypeError):
                raise InputError(f"label {index!r} is not in the candidates' index (e.g. {self._labels[:3]}...)") from None
        if by not in (None, "position"):
            raise InputError(f"by must be 'position' or 'label', got {by!r}")
        if not _is_int(index):
            raise InputError(f"index must be an integer candidate position, got {index!r}")
        if not 0 <= int(index) < self.n:
            hint = " (to pass a DataFrame index label, use by='label')" if self._frame else ""
            raise InputError(f"index {index} is not in the candidate set [0, {self.n - 1}]{hint}")
        if by is None and self._frame:
            at = self._label_pos.get(int(index))
            if at is not None and at != int(index):
                warnings.warn(f"{int(index)} is taken as a position (the row labelled {self._labels[int(index)]!r}), "
                              f"but it is also the index label of position {at}: pass by='label' for labels, or "
                              "by='position' to silence this warning", UserWarning, stacklevel=3)
        return int(index)

    # -- ask / tell --------------------------------------------------------------------
    def enqueue(self, indices, by: str | None = None) -> None:
        """Have the next asks return these candidates first, in order (an explicit initial design).

        Raises:
            InputError: a bad, repeated, evaluated, pending or failed candidate.
        """
        new = []
        busy = {p: "enqueued" for p in self._queue}
        busy.update({t["index"]: {"told": "evaluated"}.get(t["status"], t["status"]) for t in self._trials})
        for i in as_index_list(indices, "enqueue's indices"):
            p = self._position(i, by)
            if p in busy or p in new:
                raise InputError(f"candidate {p} cannot be enqueued: it is already {busy.get(p, 'enqueued')}")
            new.append(p)
        self._queue += new

    def _choose(self, q: int) -> tuple[list[int], bool]:
        """``q`` new positions (enqueued first, then random, then proposed) and whether the proposer ran."""
        idx, mean = self._means()
        excluded = np.zeros(self.n, dtype=bool)
        excluded[[t["index"] for t in self._trials]] = True  # told, pending and failed
        free = int((~excluded).sum())
        if q > free:
            raise InputError(f"Asked for {q} points but only {free} candidates are neither evaluated, pending nor failed")
        chosen = [i for i in self._queue if not excluded[i]][:q]
        excluded[chosen] = True
        # random until n_init points are told or pending; and while nothing is told, the
        # policy has nothing to condition on, so the whole batch is random
        left = q - len(chosen)
        n_random = left if len(idx) == 0 else min(left, max(0, self.n_init - len(idx) - len(self.pending) - len(chosen)))
        if n_random:
            pick = self.rng.choice(np.nonzero(~excluded)[0], size=n_random, replace=False).tolist()
            chosen += pick
            excluded[pick] = True
        proposed = q - len(chosen) > 0
        if proposed:
            if self._state is None:
                U = to_unit_cube(self.X)
                self._state = self.optimizer.prepare(U, self.cat) if self.cat.any() else self.optimizer.prepare(U)
            y = to_minimized(mean, self.maximize)
            # pending: asked and not told (and this batch's picks so far); failed points are
            # excluded but never pending, so no proposer fantasises a value for them
            pending = np.setdiff1d(np.array(self.pending + chosen, dtype=np.int64), idx)
            new = [int(a) for a in self.optimizer.propose(self._state, idx, y, excluded, q - len(chosen), self.rng,
                                                          pending=pending)]
            if len(set(new)) != len(new) or excluded[new].any():
                raise DecisionError(f"{self.optimizer.name} proposed {new}, which repeats an evaluated, pending, "
                                    "failed or already chosen candidate")
            chosen += new
        return chosen, proposed

    def _mark_asked(self, chosen: list[int]) -> None:
        now = time.time()
        self._trials += [{"index": int(a), "status": "pending", "value": None, "asked_at": now, "told_at": None}
                         for a in chosen]
        self._queue = [i for i in self._queue if i not in chosen]

    def _ask_one(self) -> tuple[int, bool]:
        """One position for the ``minimize`` loop (made pending), and whether the proposer chose it."""
        chosen, proposed = self._choose(1)
        self._mark_asked(chosen)
        return chosen[0], proposed

    def ask(self, q: int = 1) -> Asked:
        """Propose ``q`` distinct candidates, none evaluated, pending or failed; they become pending.

        Enqueued candidates (:meth:`enqueue`) come first, then random ones until ``n_init``
        points are told or pending, then the optimiser's proposals.

        Returns:
            :class:`Asked`: positions, with ``.rows`` and ``.labels``.

        Raises:
            InputError: ``q < 1`` or more points than remain free.
            DecisionError: the optimiser's scores were not finite (nothing becomes pending).
        """
        if not _is_int(q) or q < 1:
            raise InputError(f"q must be a positive integer, got {q!r}")
        chosen, _ = self._choose(int(q))
        self._mark_asked(chosen)
        out = Asked(int(a) for a in chosen)
        out.rows = self._rows.iloc[list(out)] if self._frame else self._rows[list(out)]
        out.labels = [self._labels[a] for a in out] if self._frame else list(out)
        return out

    def _pending_trial(self, p: int) -> dict | None:
        return next((t for t in self._trials if t["index"] == p and t["status"] == "pending"), None)

    def tell(self, index, value: float, by: str | None = None) -> None:
        """Record ``value`` for a candidate (its position, or its label with ``by="label"``);
        a repeated tell is a replicate (means are used).

        Raises:
            InputError: an unknown candidate, a failed one, or ``value`` NaN/inf; nothing is recorded then.
        """
        p = self._position(index, by)
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"value must be a real number within float range, got {value!r}"[:300]) from None
        if not math.isfinite(v):
            raise InputError(f"value must be finite, got {value!r} for index {index}")
        if p in self.failed:
            raise InputError(f"candidate {p} was marked failed; it takes no value")
        now = time.time()
        trial = self._pending_trial(p)
        if trial is None:
            trial = {"index": p, "status": "told", "value": v, "asked_at": None, "told_at": now}
        else:
            self._trials.remove(trial)  # trials are kept in the order they were told (pending ones where asked)
            trial.update(status="told", value=v, told_at=now)
        self._trials.append(trial)

    def mark_failed(self, index, by: str | None = None) -> None:
        """A pending candidate's trial failed: it is never proposed again and never counts as a value.

        Raises:
            InputError: the candidate is not pending.
        """
        trial = self._take_pending(index, by, "fail")
        trial.update(status="failed", told_at=time.time())
        self._trials.append(trial)

    def release(self, index, by: str | None = None) -> None:
        """Give a pending candidate back to the pool (an abandoned trial): it may be proposed again.

        Raises:
            InputError: the candidate is not pending.
        """
        self._take_pending(index, by, "be released")

    def _take_pending(self, index, by: str, what: str) -> dict:
        """Remove and return the pending trial of a candidate (an error if it is not pending)."""
        p = self._position(index, by)
        trial = self._pending_trial(p)
        if trial is None:
            raise InputError(f"candidate {p} is not pending (pending: {self.pending[:10]}), so it cannot {what}")
        self._trials.remove(trial)
        return trial

    # -- inspection ----------------------------------------------------------------------
    def to_dataframe(self):
        """One row per trial, in order: the candidate's columns (original values; ``x0``, ``x1``, ...
        for arrays), then the export's own columns, prefixed ``trial_`` so that they never
        overwrite a candidate column: ``trial_position``, ``trial_label`` (DataFrames),
        ``trial_value``, ``trial_replicates`` (tells of that candidate so far), ``trial_status``,
        ``trial_asked_at`` and ``trial_told_at`` (``pandas.Timestamp``, UTC).

        Requires pandas.

        Raises:
            InputError: a candidate column is itself named like one of the ``trial_`` columns.
        """
        import pandas as pd

        own = [f"{TRIAL_PREFIX}{c}" for c in ("position", "label", "value", "replicates", "status", "asked_at", "told_at")]
        clash = [c for c in self._rows.columns if c in own] if self._frame else []
        if clash:
            raise InputError(f"candidate columns {clash} have the names of the export's own columns; rename them")
        rows, counts = [], {}
        for t in self._trials:
            i = t["index"]
            if t["status"] == "told":
                counts[i] = counts.get(i, 0) + 1
            x = self.row(i)
            cols = x if isinstance(x, dict) else {f"x{j}": float(v) for j, v in enumerate(x)}
            mine = {"position": i, **({"label": self._labels[i]} if self._frame else {}), "value": t["value"],
                    "replicates": counts.get(i, 0), "status": t["status"], "asked_at": t["asked_at"],
                    "told_at": t["told_at"]}
            rows.append({**cols, **{TRIAL_PREFIX + k: v for k, v in mine.items()}})
        out = pd.DataFrame(rows)
        for c in (TRIAL_PREFIX + "asked_at", TRIAL_PREFIX + "told_at"):
            if c in out:
                out[c] = pd.to_datetime(out[c], unit="s", utc=True)
        return out

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dataframe` as CSV (no index column)."""
        try:
            self.to_dataframe().to_csv(path, index=False)
        except OSError as e:
            raise InputError(f"cannot write {path}: {e.strerror or e}") from None

    def plot(self, ax=None):
        """Convergence plot: the best value so far against evaluations, with every told value.

        Returns:
            The matplotlib ``Axes`` (matplotlib is needed).
        """
        import matplotlib.pyplot as plt

        if ax is None:
            ax = plt.subplots(figsize=(6, 4))[1]
        told = [t for t in self._trials if t["status"] == "told"]
        if not told:
            raise InputError("nothing has been told yet, so there is nothing to plot")
        vals = np.array([t["value"] for t in told], dtype=float)
        k = np.arange(1, len(vals) + 1)
        best = self._best_so_far(told)
        ax.scatter(k, vals, s=12, color="0.6", label="told values")
        ax.step(k, best, where="post", color="C0", label="best so far")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("value (higher is better)" if self.maximize else "value (lower is better)")
        ax.legend()
        return ax

    def _best_so_far(self, told: list[dict]) -> np.ndarray:
        """After each tell, the best mean value (replicates averaged), as :attr:`best` would say then."""
        sums: dict[int, list[float]] = {}
        means: dict[int, float] = {}
        out, best_i = [], None
        sign = -1.0 if self.maximize else 1.0
        for t in told:
            i = t["index"]
            sums.setdefault(i, []).append(t["value"])
            means[i] = _mean(sums[i])
            if best_i is None or sign * means[i] < sign * means[best_i]:
                best_i = i
            elif i == best_i:  # a replicate made the incumbent worse: look again (first-tell order breaks ties)
                best_i = min(means, key=lambda j: sign * means[j])
            out.append(means[best_i])
        return np.array(out)

    # -- persistence -------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The campaign as JSON-able data (the file format; see :data:`CAMPAIGN_SCHEMA`).

        Raises:
            InputError: the candidates cannot come back from the file as they are (a
                MultiIndex, tuple or Timestamp labels or column names, an unknown dtype).
        """
        _check_round_trip(self._spec, self._rows if self._frame else None)
        if self._frame:
            data = [[_py(v) for v in row] for row in self._rows.itertuples(index=False, name=None)]
        else:
            data = np.asarray(self._rows, dtype=np.float64).tolist()
        return {"format": FILE_FORMAT, "version": FILE_VERSION, "revision": self._revision or 0,
                "fingerprint": self._fingerprint, "spec_sha256": _spec_digest(self._spec), "n": self.n,
                "maximize": self.maximize, "seed": self.seed,
                "n_init": self.n_init, "trials": [dict(t) for t in self._trials], "queue": list(self._queue),
                "rng_state": self.rng.bit_generator.state,
                "candidates": {**self._spec, "data": data}, "settings": {"optimizer": _optimizer_settings(self.optimizer)}}

    def save(self, path: str | os.PathLike, overwrite: bool = False) -> None:
        """Write the campaign as JSON, atomically and under a lock (``<path>.lock``).

        A crash mid-write leaves the previous file intact. The file's revision must be the one
        this object loaded or last saved: a save never overwrites another process's or
        object's newer tells.

        Args:
            path: the JSON file.
            overwrite: replace an existing file this object did not load or save.

        A replaced file keeps its permissions; a new one gets the usual ones (the umask's).

        Raises:
            CampaignFileError: the file was changed since this object loaded or saved it, or it
                exists and ``overwrite`` is False; the message names the path.
            InputError: the path cannot be written (it names the path and why), or the
                candidates could not come back from the file as they are (see :meth:`to_dict`).
        """
        from filelock import FileLock, Timeout

        path = Path(path)
        try:
            with FileLock(str(path) + ".lock", timeout=60):
                current = _file_revision(path)
                if current is not None and not overwrite and current != self._revision:
                    seen = "never loaded it" if self._revision is None else f"loaded or saved revision {self._revision}"
                    raise CampaignFileError(f"{path} holds revision {current}, but this campaign {seen}: saving would "
                                            "drop someone else's tells; load it again (or pass overwrite=True)")
                data = self.to_dict()
                data["revision"] = (current or 0) + 1
                # temporary files left by a writer killed mid-save (a live one would hold the lock)
                for stale in glob.glob(glob.escape(str(path)) + ".*.tmp"):
                    Path(stale).unlink(missing_ok=True)
                tmp = path.parent / f"{path.name}.{uuid.uuid4().hex}.tmp"
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as to any new file
                try:
                    with os.fdopen(fd, "w") as fh:
                        json.dump(data, fh)
                        fh.flush()
                        os.fsync(fh.fileno())
                    if current is not None:  # keep the existing file's permissions
                        os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
                    os.replace(tmp, path)
                except BaseException:
                    Path(tmp).unlink(missing_ok=True)
                    raise
                self._revision = data["revision"]
        except Timeout:
            raise CampaignFileError(f"{path}: could not take the lock {path}.lock within 60 s") from None
        except OSError as e:
            raise InputError(f"cannot save the campaign to {path}: {e.strerror or e}") from None

    @classmethod
    def load(cls, path: str | os.PathLike, candidates=None, optimizer=None) -> "Campaign":
        """Read a campaign saved by :meth:`save`.

        Args:
            path: the JSON file.
            candidates: the candidate set, checked against the file's fingerprint and column
                spec (names, kinds, levels, flags, index labels; dtypes may differ)
                (default: the candidates stored in the file, with their dtypes).
            optimizer: proposer for the loaded campaign (default: rebuilt from the file's
                settings: the same model, checked by its SHA-256, mode, batch scheme and acquisition).

        Raises:
            CampaignFileError: (a ``ValueError``) unreadable, not a campaign file, a field that
                breaks the schema (named), inconsistent content (a repeated queue entry, an
                edited column spec), another candidate set, or a proposer that encodes
                categorical columns differently from the one the file was saved with.
        """
        given = candidates is not None
        data = _read_campaign_file(path)
        where = str(path)
        c = data["candidates"]
        legacy = data["version"] == 2  # no spec_sha256, no dtypes: read as before, unchecked
        file_spec = {k: c.get(k) for k in SPEC_KEYS}
        if not legacy and _spec_digest(file_spec) != data["spec_sha256"]:
            raise CampaignFileError(f"{where}: the candidates' column spec (names, kinds, dtypes, levels, categorical "
                                    "flags or index labels) was edited: it does not match spec_sha256")
        if optimizer is None:
            try:
                optimizer = _make_optimizer(data["settings"].get("optimizer", {}), where)
            except (InputError, KeyError, TypeError, ValueError) as e:
                if isinstance(e, CampaignFileError):
                    raise
                raise CampaignFileError(f"{where}: the optimizer cannot be rebuilt: {e}; pass optimizer=") from None
        _check_encoding(c, optimizer, where, legacy)
        try:
            if candidates is None:
                candidates = _decode_candidates(c)
            log = [col["name"] for col in c["columns"] if col["log"]]
            categorical = [col["name"] for col in c["columns"] if col.get("categorical")]
            camp = cls(candidates, maximize=data["maximize"], seed=data["seed"], optimizer=optimizer,
                       n_init=data["n_init"], log=log, categorical=categorical)
        except (InputError, KeyError, TypeError, ValueError) as e:
            raise CampaignFileError(f"{where}: the candidates cannot be rebuilt: {e}") from None
        if camp.n != data["n"]:
            raise CampaignFileError(f"{where}: field 'n' is {data['n']}, but the candidates have {camp.n} rows")
        if camp._fingerprint != data["fingerprint"]:
            raise CampaignFileError(f"{where} belongs to another candidate set (fingerprint mismatch)" if given
                                    else f"{where}: the candidate data were edited (fingerprint mismatch)")
        if not legacy:
            diff = _spec_difference({k: camp._spec.get(k) for k in SPEC_KEYS}, file_spec, dtypes=not given)
            if diff:
                raise CampaignFileError(f"{where}: " + ("the candidates given differ from the file's: " if given else
                                                        "the candidate data do not match the column spec: ") + diff)
        seen_pending, told = set(), set()
        for k, t in enumerate(data["trials"]):
            if t["index"] >= camp.n:
                raise CampaignFileError(f"{where}: trials[{k}].index {t['index']} is not in [0, {camp.n - 1}]")
            if (t["status"] == "told") != (t["value"] is not None) or (
                    t["value"] is not None and not math.isfinite(t["value"])):
                raise CampaignFileError(f"{where}: trials[{k}] has status {t['status']!r} with value {t['value']!r}")
            if t["status"] != "told" and (t["index"] in told or t["index"] in seen_pending):
                raise CampaignFileError(f"{where}: trials[{k}]: index {t['index']} is {t['status']} but was already "
                                        "told or pending")
            if t["status"] == "told" and t["index"] in seen_pending:
                raise CampaignFileError(f"{where}: trials[{k}]: index {t['index']} is told while still pending")
            (told if t["status"] == "told" else seen_pending).add(t["index"])
        for i in data.get("queue", []):
            if i >= camp.n:
                raise CampaignFileError(f"{where}: queue index {i} is not in [0, {camp.n - 1}]")
        camp._trials = [dict(t) for t in data["trials"]]
        camp._queue = list(data.get("queue", []))
        try:
            camp.rng.bit_generator.state = data["rng_state"]
        except (KeyError, TypeError, ValueError) as e:
            raise CampaignFileError(f"{where}: field 'rng_state' is malformed: {e}") from None
        camp._revision = data["revision"]
        return camp


SPEC_KEYS = ("kind", "codes", "columns", "cat", "index")  # what spec_sha256 covers (all but the data)


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _spec_digest(spec: dict) -> str:
    """SHA-256 of the whole column spec: names, kinds, dtypes, log and categorical flags, levels
    and their order, the encoding (codes or one-hot) and the index labels."""
    return hashlib.sha256(_canonical({k: spec.get(k) for k in SPEC_KEYS}).encode()).hexdigest()


def _json_scalar(v) -> bool:
    """Whether ``v`` comes back from JSON as itself (so as a label, a name or a level)."""
    return v is None or isinstance(v, (str, bool, int)) or (isinstance(v, float) and math.isfinite(v))


def _check_round_trip(spec: dict, frame) -> None:
    """Refuse, before anything is written, candidates that a campaign file could not give back as they are."""
    what = [("index label", v) for v in spec["index"] or []]
    for col in spec["columns"]:
        what.append(("column name", col["name"]))
        what += [(f"level of column {col['name']!r}", v) for v in col.get("levels", [])]
    for kind, v in what:
        if not _json_scalar(v):
            raise InputError(f"this campaign cannot be saved: the {kind} {v!r} (a {type(v).__name__}) would not come "
                             "back from the file as itself; campaign files keep str, int, float, bool or None labels, "
                             "names and levels (e.g. df.reset_index(drop=True), or flatten a MultiIndex)")
    if frame is not None:
        import pandas as pd

        for col in spec["columns"]:
            if col["dtype"] != "category" and pd.api.types.pandas_dtype(col["dtype"]) != frame[col["name"]].dtype:
                raise InputError(f"this campaign cannot be saved: column {col['name']!r} has dtype "
                                 f"{frame[col['name']].dtype}, which a campaign file cannot restore")


def _spec_difference(mine: dict, theirs: dict, dtypes: bool) -> str:
    """Where two column specs differ ('' when they agree); ``dtypes=False`` ignores the dtypes."""
    def strip(col):
        return col if dtypes else {k: v for k, v in col.items() if k != "dtype"}

    for key in ("kind", "codes", "cat", "index"):
        if _canonical(mine[key]) != _canonical(theirs[key]):
            return f"their {key} differ ({_canonical(mine[key])[:120]} against {_canonical(theirs[key])[:120]})"
    if len(mine["columns"]) != len(theirs["columns"]):
        return f"{len(mine['columns'])} columns against {len(theirs['columns'])}"
    for a, b in zip(mine["columns"], theirs["columns"]):
        if _canonical(strip(a)) != _canonical(strip(b)):
            return f"column {b['name']!r}: {_canonical(strip(a))[:200]} against {_canonical(strip(b))[:200]}"
    return ""


def _check_encoding(c: dict, optimizer, where: str, legacy: bool) -> None:
    """A file saved with a proposer that reads categorical columns as level codes (an ICEE model with
    categorical inputs) cannot be loaded with one that sees them one-hot, or the other way round:
    the encoded candidates would differ. Say so, instead of "another candidate set"."""
    codes = bool(getattr(optimizer, "categorical", False))
    has_cat = any(col["kind"] == "categorical" or col.get("categorical") for col in c["columns"])
    if legacy or not has_cat or c.get("codes") == codes:
        return
    name = getattr(optimizer, "name", type(optimizer).__name__)
    saved = "reads categorical columns as level codes" if c.get("codes") else "sees categorical columns one-hot"
    now = "reads them as level codes" if codes else "sees them one-hot"
    raise CampaignFileError(f"{where} was saved with a proposer that {saved}, but {name} {now}, so the candidates "
                            "would be encoded differently; load it with a proposer of the same kind (e.g. the one it "
                            "was saved with: leave optimizer= out), or start a new campaign")


def _decode_candidates(c: dict):
    if c["kind"] == "array":
        X = np.asarray(c["data"], dtype=np.float64)
        return X
    import pandas as pd

    names = [col["name"] for col in c["columns"]]
    df = pd.DataFrame(c["data"], columns=names)
    if c.get("index") is not None:
        if len(c["index"]) != len(df):
            raise InputError(f"index has {len(c['index'])} labels for {len(df)} rows")
        df.index = c["index"]
    for col in c["columns"]:
        name, kind, dtype = col["name"], col["kind"], col.get("dtype")
        if dtype == "category":
            df[name] = pd.Categorical(df[name], categories=col["levels"], ordered=col["ordered"])
        elif dtype is not None:  # as the column went in (str stays str, Int64 Int64, float32 float32)
            df[name] = df[name].astype(dtype)
        elif kind == "integer":  # version-2 files: no dtypes
            df[name] = df[name].astype(np.int64)
        elif kind == "bool":
            df[name] = df[name].astype(bool)
        elif kind == "float":
            df[name] = df[name].astype(np.float64)
        elif kind == "categorical" and "ordered" in col:
            df[name] = pd.Categorical(df[name], categories=col["levels"], ordered=col["ordered"])
    return df


def _file_revision(path: Path) -> int | None:
    """The revision of the campaign file at ``path`` (None when there is none); a file that is
    not a campaign refuses the save."""
    if not path.exists():
        return None
    try:
        rev = json.loads(path.read_text()).get("revision")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError, RecursionError):
        raise CampaignFileError(f"{path} exists and is not a readable campaign file; refusing to overwrite it") from None
    if isinstance(rev, bool) or not isinstance(rev, int):
        raise CampaignFileError(f"{path} exists and has no valid 'revision'; refusing to overwrite it")
    return rev


def _validator(version: int):
    """A schema validator whose "integer" is an int, never a float such as 1.0 (nor a bool)."""
    import copy

    import jsonschema

    base = jsonschema.Draft202012Validator
    strict = jsonschema.validators.extend(base, type_checker=base.TYPE_CHECKER.redefine(
        "integer", lambda checker, v: type(v) is int))
    schema = CAMPAIGN_SCHEMA
    if version == 2:  # before spec_sha256
        schema = copy.deepcopy(CAMPAIGN_SCHEMA)
        schema["required"].remove("spec_sha256")
        schema["properties"]["version"]["const"] = 2
    return strict(schema)


def _read_campaign_file(path) -> dict:
    """Parse and validate a campaign file against :data:`CAMPAIGN_SCHEMA` (the one place)."""
    import jsonschema

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise CampaignFileError(f"{path} is not a readable campaign file: {type(e).__name__}: {e}"[:500]) from None
    if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
        raise CampaignFileError(f"{path} is not an icee-bo campaign file (expected format {FILE_FORMAT!r})")
    version = data.get("version")
    if type(version) is not int or version not in (2, FILE_VERSION):  # 2.0 or True is not a version
        raise CampaignFileError(f"{path} has campaign file version {version!r}; this icee-bo reads 2 and {FILE_VERSION}")
    if version == 2:
        warnings.warn(f"{path} is a version-2 campaign file: its column spec is not checked for edits; "
                      "saving it again writes version 3", UserWarning, stacklevel=3)
    try:
        _validator(version).validate(data)
    except jsonschema.ValidationError as e:
        field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path).lstrip(".") or "(top level)"
        raise CampaignFileError(f"{path}: field {field}: {e.message}"[:500]) from None
    except RecursionError:
        raise CampaignFileError(f"{path}: nested too deeply to be a campaign file") from None
    return data
