"""Ask/tell campaigns for experiments that run outside Python.

A :class:`Campaign` owns a candidate set, the values told so far, the pending points
(asked, not yet told), its random stream and its proposer's per-candidate-set state
(``Proposer.prepare``'s return value). ``Optimizer.minimize`` is a loop of ``ask`` and
``tell`` on a campaign, so there is one decision loop, and the maximisation sign is
converted in one place (:func:`~icee_bo.candidates.to_minimized`, here).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from icee_bo.candidates import as_candidate_array, fingerprint, to_minimized, to_unit_cube
from icee_bo.errors import CampaignFileError, DecisionError, InputError

__all__ = ["Campaign", "Asked", "Best", "encode_candidates"]

FILE_FORMAT = "icee-bo-campaign"
FILE_VERSION = 1


class Asked(list):
    """The indices returned by :meth:`Campaign.ask` (a list of int), with ``.rows``: the
    candidates in their original form (DataFrame rows or array rows)."""

    rows: Any = None


@dataclass(frozen=True)
class Best:
    """The best candidate so far: its index, original row and (mean) value."""

    index: int
    x: Any
    value: float


def encode_candidates(candidates) -> tuple[np.ndarray, dict | None]:
    """Numeric ``(N, d)`` encoding of candidates, and a description of DataFrame columns.

    DataFrame columns: floats as they are, integers as ordinal values, booleans as 0/1,
    strings/categoricals one-hot (one column per level, levels sorted).

    Raises:
        ValueError: a column of another type (dates, complex numbers, mixed objects).
    """
    try:
        import pandas as pd
    except ImportError:  # pandas is optional
        pd = None
    if pd is None or not isinstance(candidates, pd.DataFrame):
        return as_candidate_array(candidates), None
    df = candidates
    if df.shape[0] == 0 or df.shape[1] == 0:
        raise InputError(f"candidates must be non-empty, got a DataFrame of shape {df.shape}")
    cols, spec = [], []
    for name in df.columns:
        s = df[name]
        kind = s.dtype.kind
        if isinstance(s.dtype, pd.CategoricalDtype) or kind in "OSU" or pd.api.types.is_string_dtype(s.dtype):
            values = s.astype(object)
            if not all(isinstance(v, str) for v in values):
                bad = next(v for v in values if not isinstance(v, str))
                raise InputError(f"Column {name!r} mixes strings with {type(bad).__name__} values ({bad!r}); "
                                 "expected numbers, booleans or strings only")
            levels = sorted(set(values))
            cols.append(np.stack([(values == lv).to_numpy(dtype=np.float64) for lv in levels], 1))
            spec.append({"name": str(name), "kind": "categorical", "levels": levels})
        elif kind == "b":
            cols.append(s.to_numpy(dtype=np.float64)[:, None])
            spec.append({"name": str(name), "kind": "bool"})
        elif kind in "iu":
            cols.append(s.to_numpy(dtype=np.float64)[:, None])
            spec.append({"name": str(name), "kind": "integer"})
        elif kind == "f":
            cols.append(s.to_numpy(dtype=np.float64)[:, None])
            spec.append({"name": str(name), "kind": "float"})
        else:
            raise InputError(f"Column {name!r} has unsupported dtype {s.dtype}; expected float, integer, bool, "
                             "string or categorical columns")
    X = as_candidate_array(np.concatenate(cols, 1))
    return X, {"columns": spec}


class Campaign:
    """Ask/tell optimisation over a fixed candidate set.

    Args:
        candidates: ``(N, d)`` array-like, or a pandas DataFrame (see :func:`encode_candidates`).
        maximize: maximise the told values instead of minimising them.
        seed: seed of the campaign's random stream (saved with the campaign).
        optimizer: a proposer (default ``Optimizer()``, the shipped ICEE model).
        n_init: points proposed at random before the first value is told.

    Example:
        >>> import numpy as np
        >>> from icee_bo import Campaign
        >>> camp = Campaign(np.random.default_rng(0).random((100, 2)), seed=0)
        >>> batch = camp.ask(2)
        >>> camp.tell(batch[0], 0.5); camp.tell(batch[1], 0.2)
        >>> camp.best.value
        0.2
    """

    def __init__(self, candidates, maximize: bool = False, seed: int | None = 0, optimizer=None, n_init: int = 1):
        self.candidates = candidates
        self.X, self._columns = encode_candidates(candidates)
        # rows in their original form, for results (arrays: the validated float array)
        self._rows = candidates if self._columns is not None else (
            candidates if isinstance(candidates, np.ndarray) and candidates.ndim == 2 else self.X)
        if optimizer is None:
            from icee_bo.optimizer import Optimizer

            optimizer = Optimizer()
        d_max = getattr(optimizer, "d_max", None)
        if d_max is not None and self.X.shape[1] > d_max:
            raise InputError(f"candidates encode to d={self.X.shape[1]} columns, but the model supports at most d_max={d_max}")
        if isinstance(n_init, bool) or not isinstance(n_init, (int, np.integer)) or n_init < 1:
            raise InputError(f"n_init must be a positive integer, got {n_init!r}")
        self.optimizer = optimizer
        self.maximize = bool(maximize)
        self.n_init = n_init
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._told: list[tuple[int, float]] = []  # (index, value as told), in order
        self._pending: list[int] = []
        self._queue: list[int] = []  # enqueued indices, asked before any proposal
        self._fingerprint = fingerprint(self.X)
        self._state = None  # the proposer's state for this candidate set, made at the first proposal

    # -- state -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of candidates."""
        return self.X.shape[0]

    @property
    def pending(self) -> list[int]:
        """Indices asked and not yet told."""
        return list(self._pending)

    @property
    def history(self) -> list[dict]:
        """Every tell in order: ``{"index", "x", "value"}`` (``x`` in the original form)."""
        return [{"index": i, "x": self.row(i), "value": v} for i, v in self._told]

    def row(self, i: int):
        """Candidate ``i`` in its original form (a DataFrame row as a dict, or an array row)."""
        if self._columns is not None:
            return self._rows.iloc[int(i)].to_dict()
        return self._rows[int(i)]

    def _means(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique told indices (first-tell order) and the mean of their values."""
        sums: dict[int, list[float]] = {}
        for i, v in self._told:
            sums.setdefault(i, []).append(v)
        idx = np.array(list(sums), dtype=np.int64)
        return idx, np.array([float(np.mean(v)) for v in sums.values()])

    @property
    def best(self) -> Best | None:
        """Best candidate by mean told value, or None before the first tell."""
        if not self._told:
            return None
        idx, mean = self._means()
        k = int(np.argmin(to_minimized(mean, self.maximize)))
        return Best(index=int(idx[k]), x=self.row(int(idx[k])), value=float(mean[k]))

    # -- ask / tell --------------------------------------------------------------------
    def enqueue(self, indices) -> None:
        """Have the next asks return these candidates first, in order (an explicit initial design).

        Raises:
            InputError: a non-integer, out-of-range, repeated, evaluated or pending index.
        """
        new = []
        for i in list(indices):
            if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) or not 0 <= int(i) < self.n:
                raise InputError(f"enqueued index {i!r} is not a candidate index in [0, {self.n - 1}]")
            if int(i) in self._queue or int(i) in new or int(i) in self._pending or int(i) in self._means()[0]:
                raise InputError(f"enqueued index {int(i)} is already enqueued, pending or evaluated")
            new.append(int(i))
        self._queue += new

    def _excluded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx, mean = self._means()
        excluded = np.zeros(self.n, dtype=bool)
        excluded[idx] = True
        excluded[self._pending] = True
        return idx, mean, excluded

    def _choose(self, q: int) -> tuple[list[int], bool]:
        """``q`` new indices (enqueued first, then random, then proposed) and whether the proposer ran."""
        idx, mean, excluded = self._excluded()
        free = int((~excluded).sum())
        if q > free:
            raise InputError(f"Asked for {q} points but only {free} candidates are neither evaluated nor pending")
        chosen = [i for i in self._queue if not excluded[i]][:q]
        excluded[chosen] = True
        # random until n_init points are told or pending; and while nothing is told, the
        # policy has nothing to condition on, so the whole batch is random
        left = q - len(chosen)
        n_random = left if len(idx) == 0 else min(left, max(0, self.n_init - len(idx) - len(self._pending) - len(chosen)))
        if n_random:
            pick = self.rng.choice(np.nonzero(~excluded)[0], size=n_random, replace=False).tolist()
            chosen += pick
            excluded[pick] = True
        proposed = q - len(chosen) > 0
        if proposed:
            if self._state is None:
                self._state = self.optimizer.prepare(to_unit_cube(self.X))
            y = to_minimized(mean, self.maximize)
            new = [int(a) for a in self.optimizer.propose(self._state, idx, y, excluded, q - len(chosen), self.rng)]
            if len(set(new)) != len(new) or excluded[new].any():
                raise DecisionError(f"{self.optimizer.name} proposed {new}, which repeats an evaluated, pending or "
                                   "already chosen candidate")
            chosen += new
        return chosen, proposed

    def _ask_one(self) -> tuple[int, bool]:
        """One index for the ``minimize`` loop (made pending), and whether the proposer chose it."""
        chosen, proposed = self._choose(1)
        self._pending += chosen
        self._queue = [i for i in self._queue if i not in chosen]
        return chosen[0], proposed

    def ask(self, q: int = 1) -> Asked:
        """Propose ``q`` distinct candidates, none evaluated or pending; they become pending.

        Enqueued candidates (:meth:`enqueue`) come first, then random ones until ``n_init``
        points are told or pending, then the optimiser's proposals.

        Raises:
            InputError: ``q < 1`` or more points than remain unevaluated and not pending.
            DecisionError: the optimiser's scores were not finite (nothing becomes pending).
        """
        if isinstance(q, bool) or not isinstance(q, (int, np.integer)) or q < 1:
            raise InputError(f"q must be a positive integer, got {q!r}")
        chosen, _ = self._choose(int(q))
        self._pending += chosen
        self._queue = [i for i in self._queue if i not in chosen]
        out = Asked(int(a) for a in chosen)
        out.rows = self._rows.iloc[list(out)] if self._columns is not None else self._rows[list(out)]
        return out

    def tell(self, index: int, value: float) -> None:
        """Record ``value`` for candidate ``index``; a repeated tell is a replicate (means are used).

        Raises:
            ValueError: ``index`` not in ``[0, N)`` or ``value`` NaN/inf; nothing is recorded then.
        """
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise InputError(f"index must be an integer candidate index, got {index!r}")
        if not 0 <= int(index) < self.n:
            raise InputError(f"index {index} is not in the candidate set [0, {self.n - 1}]")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise InputError(f"value must be a real number, got {value!r}") from None
        if not math.isfinite(v):
            raise InputError(f"value must be finite, got {value!r} for index {index}")
        self._told.append((int(index), v))
        if int(index) in self._pending:
            self._pending.remove(int(index))

    # -- persistence -------------------------------------------------------------------
    def to_dict(self) -> dict:
        cands = self.candidates.to_dict("split") if self._columns is not None else self.X.tolist()
        if self._columns is not None:
            cands = {"columns": [str(c) for c in cands["columns"]], "data": cands["data"],
                     "dtypes": [str(t) for t in self.candidates.dtypes]}
        return {"format": FILE_FORMAT, "version": FILE_VERSION, "fingerprint": self._fingerprint, "n": self.n,
                "maximize": self.maximize, "seed": self.seed, "n_init": self.n_init,
                "history": [[i, v] for i, v in self._told], "pending": list(self._pending),
                "rng_state": self.rng.bit_generator.state, "candidates": cands,
                "dataframe": self._columns is not None}

    def save(self, path: str | os.PathLike) -> None:
        """Write the campaign as JSON, atomically: a crash mid-write leaves the previous file intact."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w") as fh:
            json.dump(self.to_dict(), fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike, candidates=None, optimizer=None) -> "Campaign":
        """Read a campaign saved by :meth:`save`.

        Args:
            path: the JSON file.
            candidates: the candidate set, checked against the file's fingerprint
                (default: the candidates stored in the file).
            optimizer: proposer for the loaded campaign (default ``Optimizer()``).

        Raises:
            CampaignFileError: (a ``ValueError``) not valid JSON, not a campaign file, corrupted
                content, or a file that belongs to another candidate set.
        """
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CampaignFileError(f"{path} is not a readable campaign file: {e}") from None
        if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
            raise CampaignFileError(f"{path} is not an icee-bo campaign file (expected format {FILE_FORMAT!r})")
        if data.get("version") != FILE_VERSION:
            raise CampaignFileError(f"{path} has campaign file version {data.get('version')!r}; this icee-bo reads {FILE_VERSION}")
        try:
            if candidates is None:
                c = data["candidates"]
                if data["dataframe"]:
                    import pandas as pd

                    candidates = pd.DataFrame(c["data"], columns=c["columns"]).astype(dict(zip(c["columns"], c["dtypes"])))
                else:
                    candidates = np.asarray(c, dtype=np.float64)
            camp = cls(candidates, maximize=bool(data["maximize"]), seed=data["seed"], optimizer=optimizer,
                       n_init=int(data["n_init"]))
            if camp._fingerprint != data["fingerprint"]:
                raise CampaignFileError(f"{path} belongs to another candidate set (fingerprint mismatch)")
            told = [(int(i), float(v)) for i, v in data["history"]]
            pending = [int(i) for i in data["pending"]]
            for i, v in told:
                if not 0 <= i < camp.n or not math.isfinite(v):
                    raise CampaignFileError(f"{path} has an invalid history entry {[i, v]}")
            if any(not 0 <= i < camp.n for i in pending) or len(set(pending)) != len(pending):
                raise CampaignFileError(f"{path} has invalid pending indices {pending}")
            camp._told, camp._pending = told, pending
            camp.rng.bit_generator.state = data["rng_state"]
        except (KeyError, TypeError, AttributeError) as e:
            raise CampaignFileError(f"{path} is a corrupted campaign file: missing or malformed {e}") from None
        return camp
