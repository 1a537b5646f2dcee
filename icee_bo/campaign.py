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

import json
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from icee_bo.candidates import as_candidate_array, fingerprint, is_log_scaled, to_minimized, to_unit_cube
from icee_bo.errors import CampaignFileError, DecisionError, InputError

__all__ = ["Campaign", "Asked", "Best", "encode_candidates", "CAMPAIGN_SCHEMA"]

FILE_FORMAT = "icee-bo-campaign"
FILE_VERSION = 2
STATUSES = ("pending", "told", "failed")

_index = {"type": "integer", "minimum": 0}
_time = {"type": ["number", "null"]}
CAMPAIGN_SCHEMA: dict = {
    "type": "object",
    "required": ["format", "version", "revision", "fingerprint", "n", "maximize", "seed", "n_init", "trials",
                 "rng_state", "candidates", "settings"],
    "properties": {
        "format": {"const": FILE_FORMAT},
        "version": {"type": "integer", "const": FILE_VERSION},
        "revision": {"type": "integer", "minimum": 0},
        "fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "n": {"type": "integer", "minimum": 1},
        "maximize": {"type": "boolean"},
        "seed": {"type": ["integer", "null"]},
        "n_init": {"type": "integer", "minimum": 1},
        "trials": {"type": "array", "items": {
            "type": "object", "required": ["index", "status", "value", "asked_at", "told_at"],
            "additionalProperties": False,
            "properties": {"index": _index, "status": {"enum": list(STATUSES)}, "value": {"type": ["number", "null"]},
                           "asked_at": _time, "told_at": _time}}},
        "queue": {"type": "array", "items": _index},
        "rng_state": {"type": "object"},
        "candidates": {"type": "object", "required": ["kind", "data", "columns"], "properties": {
            "kind": {"enum": ["array", "dataframe"]},
            "data": {"type": "array", "items": {"type": "array"}},
            "index": {"type": ["array", "null"]},
            "columns": {"type": "array", "items": {
                "type": "object", "required": ["name", "kind", "log"],
                "properties": {"kind": {"enum": ["float", "integer", "bool", "categorical"]},
                               "log": {"type": "boolean"}, "levels": {"type": "array"},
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
        names, kinds, values = [], [], []
        for name in df.columns:
            s = df[name]
            kind = s.dtype.kind
            names.append(_py(name))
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
    return X, {"kind": "dataframe" if frame else "array", "columns": spec, "cat": cat,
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
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
                raise InputError(f"seed must be an integer or None, got {seed!r}")
            seed = int(seed)
        if isinstance(n_init, bool) or not isinstance(n_init, (int, np.integer)) or n_init < 1:
            raise InputError(f"n_init must be a positive integer, got {n_init!r}")
        self.candidates = candidates
        if optimizer is None:
            from icee_bo.optimizer import Optimizer

            optimizer = Optimizer()
        self.X, self._spec = encode_candidates(candidates, log, categorical,
                                               codes=bool(getattr(optimizer, "categorical", False)))
        self.cat = np.asarray(self._spec["cat"], dtype=bool)
        self._frame = self._spec["kind"] == "dataframe"
        # rows in their original form, for results (arrays: the validated float array)
        self._rows = candidates if self._frame else (
            candidates if isinstance(candidates, np.ndarray) and candidates.ndim == 2 else as_candidate_array(candidates))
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
        return idx, np.array([float(np.mean(v)) for v in sums.values()])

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
    def _position(self, index, by: str = "position") -> int:
        if by == "label":
            if not self._frame:
                raise InputError("by='label' needs DataFrame candidates; array candidates have positions only")
            try:
                return self._labels.index(_py(index))
            except ValueError:
                raise InputError(f"label {index!r} is not in the candidates' index (e.g. {self._labels[:3]}...)") from None
        if by != "position":
            raise InputError(f"by must be 'position' or 'label', got {by!r}")
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise InputError(f"index must be an integer candidate position, got {index!r}")
        if not 0 <= int(index) < self.n:
            hint = " (to pass a DataFrame index label, use by='label')" if self._frame else ""
            raise InputError(f"index {index} is not in the candidate set [0, {self.n - 1}]{hint}")
        return int(index)

    # -- ask / tell --------------------------------------------------------------------
    def enqueue(self, indices, by: str = "position") -> None:
        """Have the next asks return these candidates first, in order (an explicit initial design).

        Raises:
            InputError: a bad, repeated, evaluated, pending or failed candidate.
        """
        new = []
        busy = set(self._queue) | {t["index"] for t in self._trials}
        for i in list(indices):
            p = self._position(i, by)
            if p in busy or p in new:
                raise InputError(f"enqueued index {p} is already enqueued, pending, evaluated or failed")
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
            new = [int(a) for a in self.optimizer.propose(self._state, idx, y, excluded, q - len(chosen), self.rng)]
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
        if isinstance(q, bool) or not isinstance(q, (int, np.integer)) or q < 1:
            raise InputError(f"q must be a positive integer, got {q!r}")
        chosen, _ = self._choose(int(q))
        self._mark_asked(chosen)
        out = Asked(int(a) for a in chosen)
        out.rows = self._rows.iloc[list(out)] if self._frame else self._rows[list(out)]
        out.labels = [self._labels[a] for a in out] if self._frame else list(out)
        return out

    def _pending_trial(self, p: int) -> dict | None:
        return next((t for t in self._trials if t["index"] == p and t["status"] == "pending"), None)

    def tell(self, index, value: float, by: str = "position") -> None:
        """Record ``value`` for a candidate (its position, or its label with ``by="label"``);
        a repeated tell is a replicate (means are used).

        Raises:
            InputError: an unknown candidate, a failed one, or ``value`` NaN/inf; nothing is recorded then.
        """
        p = self._position(index, by)
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(f"value must be a real number, got {value!r}") from None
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

    def mark_failed(self, index, by: str = "position") -> None:
        """A pending candidate's trial failed: it is never proposed again and never counts as a value.

        Raises:
            InputError: the candidate is not pending.
        """
        trial = self._take_pending(index, by, "fail")
        trial.update(status="failed", told_at=time.time())
        self._trials.append(trial)

    def release(self, index, by: str = "position") -> None:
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
        """One row per trial, in order: the candidate's columns (original values), ``position``,
        ``label`` (DataFrames), ``value``, ``replicates`` (tells of that candidate so far),
        ``status``, ``asked_at`` and ``told_at`` (``pandas.Timestamp``, UTC).

        Requires pandas.
        """
        import pandas as pd

        rows, counts = [], {}
        for t in self._trials:
            i = t["index"]
            if t["status"] == "told":
                counts[i] = counts.get(i, 0) + 1
            x = self.row(i)
            cols = x if isinstance(x, dict) else {f"x{j}": float(v) for j, v in enumerate(x)}
            rows.append({**cols, "position": i, **({"label": self._labels[i]} if self._frame else {}),
                         "value": t["value"], "replicates": counts.get(i, 0), "status": t["status"],
                         "asked_at": t["asked_at"], "told_at": t["told_at"]})
        out = pd.DataFrame(rows)
        for c in ("asked_at", "told_at"):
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
        vals = np.array([t["value"] for t in self._trials if t["status"] == "told"], dtype=float)
        if len(vals) == 0:
            raise InputError("nothing has been told yet, so there is nothing to plot")
        k = np.arange(1, len(vals) + 1)
        best = np.maximum.accumulate(vals) if self.maximize else np.minimum.accumulate(vals)
        ax.scatter(k, vals, s=12, color="0.6", label="told values")
        ax.step(k, best, where="post", color="C0", label="best so far")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("value (higher is better)" if self.maximize else "value (lower is better)")
        ax.legend()
        return ax

    # -- persistence -------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The campaign as JSON-able data (the file format; see :data:`CAMPAIGN_SCHEMA`)."""
        if self._frame:
            data = [[_py(v) for v in row] for row in self._rows.itertuples(index=False, name=None)]
        else:
            data = np.asarray(self._rows, dtype=np.float64).tolist()
        return {"format": FILE_FORMAT, "version": FILE_VERSION, "revision": self._revision or 0,
                "fingerprint": self._fingerprint, "n": self.n, "maximize": self.maximize, "seed": self.seed,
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

        Raises:
            CampaignFileError: the file was changed since this object loaded or saved it, or it
                exists and ``overwrite`` is False; the message names the path.
            InputError: the path cannot be written (it names the path and why).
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
                fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
                try:
                    with os.fdopen(fd, "w") as fh:
                        json.dump(data, fh)
                        fh.flush()
                        os.fsync(fh.fileno())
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
            candidates: the candidate set, checked against the file's fingerprint
                (default: the candidates stored in the file).
            optimizer: proposer for the loaded campaign (default: rebuilt from the file's
                settings: the same model, checked by its SHA-256, mode, batch scheme and acquisition).

        Raises:
            CampaignFileError: (a ``ValueError``) unreadable, not a campaign file, a field that
                breaks the schema (named), inconsistent content, or another candidate set.
        """
        data = _read_campaign_file(path)
        where = str(path)
        c = data["candidates"]
        try:
            if candidates is None:
                candidates = _decode_candidates(c)
            log = [col["name"] for col in c["columns"] if col["log"]]
            categorical = [col["name"] for col in c["columns"] if col.get("categorical")]
            if optimizer is None:
                optimizer = _make_optimizer(data["settings"].get("optimizer", {}), where)
            camp = cls(candidates, maximize=data["maximize"], seed=data["seed"], optimizer=optimizer,
                       n_init=data["n_init"], log=log, categorical=categorical)
        except (InputError, KeyError, TypeError, ValueError) as e:
            if isinstance(e, CampaignFileError):
                raise
            raise CampaignFileError(f"{where}: the candidates cannot be rebuilt: {e}") from None
        if camp.n != data["n"]:
            raise CampaignFileError(f"{where}: field 'n' is {data['n']}, but the candidates have {camp.n} rows")
        if camp._fingerprint != data["fingerprint"]:
            raise CampaignFileError(f"{where} belongs to another candidate set (fingerprint mismatch)")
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
        name, kind = col["name"], col["kind"]
        if kind == "integer":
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


def _read_campaign_file(path) -> dict:
    """Parse and validate a campaign file against :data:`CAMPAIGN_SCHEMA` (the one place)."""
    import jsonschema

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise CampaignFileError(f"{path} is not a readable campaign file: {type(e).__name__}: {e}"[:500]) from None
    if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
        raise CampaignFileError(f"{path} is not an icee-bo campaign file (expected format {FILE_FORMAT!r})")
    if data.get("version") != FILE_VERSION or isinstance(data.get("version"), bool):
        raise CampaignFileError(f"{path} has campaign file version {data.get('version')!r}; this icee-bo reads {FILE_VERSION}")
    try:
        jsonschema.validate(data, CAMPAIGN_SCHEMA)
    except jsonschema.ValidationError as e:
        field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path).lstrip(".") or "(top level)"
        raise CampaignFileError(f"{path}: field {field}: {e.message}"[:500]) from None
    except RecursionError:
        raise CampaignFileError(f"{path}: nested too deeply to be a campaign file") from None
    return data
