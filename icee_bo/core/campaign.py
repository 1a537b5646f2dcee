"""Ask/tell campaigns for experiments that run outside Python.

A :class:`Campaign` is the ask/tell core (:class:`~icee_bo.core.asktell.AskTell`: candidates,
trials, random stream, the proposer's state) with what a person running experiments needs
beside it: DataFrame labels (``by="label"``), the candidates' rows as they went in, files
(:mod:`icee_bo.core.campaign_file`), export and plots (:mod:`icee_bo.core.campaign_export`),
and a default proposer (the shipped ICEE model, through :mod:`icee_bo.core.registry`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from icee_bo.candidates import as_candidate_array, as_index_list, fingerprint
from icee_bo.core import campaign_export as export
from icee_bo.core import campaign_file as cfile
from icee_bo.core import registry
from icee_bo.core.asktell import SEED_DEFAULT, AskTell
from icee_bo.core.encoding import LOG_DEFAULT, py_scalar
from icee_bo.core.proposer import traits
from icee_bo.core.trials import TrialLog
from icee_bo.errors import CampaignFileError, InputError

__all__ = ["Campaign", "Asked", "Best"]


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


def _private_rows(candidates, frame: bool):
    """The candidates' rows as given, in a private copy: later edits of the caller's frame or
    array change nothing here (arrays are read-only, so ``best.x`` is too)."""
    if frame:
        dup = candidates.index[candidates.index.duplicated()].unique()
        if len(dup):
            raise InputError(f"the DataFrame's index labels must be unique, but {[py_scalar(v) for v in dup[:5]]} "
                             "label more than one row (by='label' could not tell them apart); "
                             "use df.reset_index(drop=True) or another unique index")
        return candidates.copy(deep=True)
    numeric = isinstance(candidates, np.ndarray) and candidates.ndim == 2 and candidates.dtype.kind in "biuf"
    rows = np.array(candidates) if numeric else as_candidate_array(candidates).copy()
    rows.setflags(write=False)
    return rows


class Campaign(AskTell):
    """Ask/tell optimisation over a fixed candidate set.

    Methods take a candidate's *position* (0..N-1) unless ``by="label"`` is given, which
    takes a DataFrame's index label instead.

    Args:
        candidates: ``(N, d)`` array-like, or a pandas DataFrame (see
            :func:`~icee_bo.core.encoding.encode_candidates`).
        maximize: maximise the told values instead of minimising them.
        seed: seed of the campaign's random stream (saved with the campaign; default 0, as ``minimize``'s).
        optimizer: a proposer (default ``Optimizer()``, the shipped ICEE model).
        n_init: points proposed at random before the first value is told.
        log: log-scaled columns: ``"auto"`` (default, as ``minimize``'s), None, or a list
            (see :func:`~icee_bo.core.encoding.encode_candidates`).
        categorical: numeric columns (names or positions) whose values are unordered labels
            (string columns are categorical already). An ICEE model with categorical inputs
            compares them by match/mismatch; other proposers see the values as given.

    Example:
        >>> import numpy as np
        >>> from icee_bo import Campaign
        >>> camp = Campaign(np.random.default_rng(0).random((100, 2)), seed=0)
        >>> batch = camp.ask(2)
        >>> camp.tell(batch[0], 0.5); camp.tell(batch[1], 0.2)
        >>> camp.best.value
        0.2
    """

    def __init__(self, candidates, maximize: bool = False, seed: int | None = SEED_DEFAULT, optimizer=None,
                 n_init: int = 1, log=LOG_DEFAULT, categorical=None):
        super().__init__(candidates, registry.default_proposer() if optimizer is None else optimizer,
                         maximize=maximize, seed=seed, n_init=n_init, log=log, categorical=categorical)
        self._spec = self.encoder.spec
        self._frame = self._spec["kind"] == "dataframe"
        self._rows = _private_rows(candidates, self._frame)
        self.candidates = self._rows
        self._fingerprint = fingerprint(self.X)
        self._revision: int | None = None  # the file revision this object loaded or last saved
        self._labels = list(self._spec["index"]) if self._frame else None
        self._label_pos = {lab: p for p, lab in enumerate(self._labels)} if self._frame else None

    # -- state -----------------------------------------------------------------------
    @property
    def log_columns(self) -> list:
        """Names (DataFrames) or positions (arrays) of the columns encoded on a log scale."""
        return self.encoder.log_columns

    @property
    def history(self) -> list[dict]:
        """Every tell in order: ``{"index", "x", "value"}`` (``x`` in the original form)."""
        return [{"index": t.index, "x": self.row(t.index), "value": t.value} for t in self.log.told()]

    def row(self, i: int):
        """Candidate at position ``i`` in its original form: a dict of Python scalars (ints
        stay ints) for a DataFrame, else an array row."""
        if self._frame:
            return {c: py_scalar(self._rows[c].iat[int(i)]) for c in self._rows.columns}
        return self._rows[int(i)]

    @property
    def best(self) -> Best | None:
        """Best candidate by mean told value, or None before the first tell."""
        b = self.best_position()
        return None if b is None else Best(index=b[0], x=self.row(b[0]), value=b[1])

    def __repr__(self) -> str:
        best = self.best
        b = "none yet" if best is None else f"{best.value:.6g} at {best.index}"
        return (f"Campaign(n={self.n}, d={self.X.shape[1]}, {'maximize' if self.maximize else 'minimize'}, "
                f"told={len(self.log.means()[0])}, pending={len(self.pending)}, failed={len(self.failed)}, best={b}, "
                f"optimizer={self.traits.name})")

    # -- positions and labels --------------------------------------------------------
    def _position(self, index, by: str | None = None) -> int:
        """The position of a candidate given by position (``by`` None or "position") or label."""
        if by == "label":
            if not self._frame:
                raise InputError("by='label' needs DataFrame candidates; array candidates have positions only "
                                 "(pass the position itself)")
            try:
                return self._label_pos[py_scalar(index)]
            except (KeyError, TypeError):
                raise InputError(f"label {index!r} is not in the candidates' index (e.g. {self._labels[:3]}...)") from None
        if by not in (None, "position"):
            raise InputError(f"by must be 'position' or 'label', got {by!r}")
        p = self.check_position(index, " (to pass a DataFrame index label, use by='label')" if self._frame else "")
        if by is None and self._frame:
            at = self._label_pos.get(p)
            if at is not None and at != p:
                warnings.warn(f"{p} is taken as a position (the row labelled {self._labels[p]!r}), "
                              f"but it is also the index label of position {at}: pass by='label' for labels, or "
                              "by='position' to silence this warning", UserWarning, stacklevel=3)
        return p

    # -- ask / tell --------------------------------------------------------------------
    def enqueue(self, indices, by: str | None = None) -> None:
        """Have the next asks return these candidates first, in order (an explicit initial design).

        Raises:
            InputError: a bad, repeated, evaluated, pending or failed candidate.
        """
        positions = [self._position(i, by) for i in as_index_list(indices, "enqueue's indices")]
        self.log.enqueue(self.check_enqueue(positions))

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
        out = Asked(self.ask_positions(q).positions)
        out.rows = self._rows.iloc[list(out)] if self._frame else self._rows[list(out)]
        out.labels = [self._labels[a] for a in out] if self._frame else list(out)
        return out

    def tell(self, index, value: float, by: str | None = None) -> None:
        """Record ``value`` for a candidate (its position, or its label with ``by="label"``);
        a repeated tell is a replicate (means are used).

        Raises:
            InputError: an unknown candidate, a failed one, or ``value`` NaN/inf; nothing is recorded then.
        """
        self.tell_position(self._position(index, by), value)

    def mark_failed(self, index, by: str | None = None) -> None:
        """A pending candidate's trial failed: it is never proposed again and never counts as a value.

        Raises:
            InputError: the candidate is not pending.
        """
        self.fail_position(self._position(index, by))

    def release(self, index, by: str | None = None) -> None:
        """Give a pending candidate back to the pool (an abandoned trial): it may be proposed again.

        Raises:
            InputError: the candidate is not pending.
        """
        self.release_position(self._position(index, by))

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
        return export.trials_dataframe(self.log.trials, self.row, self._labels,
                                       list(self._rows.columns) if self._frame else None)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dataframe` as CSV (no index column)."""
        export.write_csv(self.to_dataframe(), path)

    def plot(self, ax=None):
        """Convergence plot: the best value so far against evaluations, with every told value.

        Returns:
            The matplotlib ``Axes`` (matplotlib is needed).
        """
        return export.plot_trials(self.log.told(), self.maximize, ax)

    # -- persistence -------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The campaign as JSON-able data (the file format; see :data:`~icee_bo.core.campaign_file.CAMPAIGN_SCHEMA`).

        Raises:
            InputError: the candidates cannot come back from the file as they are (a
                MultiIndex, tuple or Timestamp labels or column names, an unknown dtype).
        """
        cfile.check_round_trip(self._spec, self._rows if self._frame else None)
        if self._frame:
            data = [[py_scalar(v) for v in row] for row in self._rows.itertuples(index=False, name=None)]
        else:
            data = np.asarray(self._rows, dtype=np.float64).tolist()
        trials, queue = self.log.to_records()
        return {"format": cfile.FILE_FORMAT, "version": cfile.FILE_VERSION, "revision": self._revision or 0,
                "fingerprint": self._fingerprint, "spec_sha256": cfile.spec_digest(self._spec), "n": self.n,
                "maximize": self.maximize, "seed": self.seed, "n_init": self.n_init, "trials": trials, "queue": queue,
                "rng_state": self.rng.bit_generator.state, "candidates": {**self._spec, "data": data},
                "settings": {"optimizer": registry.settings_of(self.optimizer)}}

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
        self._revision = cfile.write_campaign_file(path, self.to_dict, self._revision, overwrite)

    @classmethod
    def load(cls, path: str | os.PathLike, candidates=None, optimizer=None) -> "Campaign":
        """Read a campaign saved by :meth:`save`.

        Args:
            path: the JSON file.
            candidates: the candidate set, checked against the file's fingerprint and column
                spec (names, kinds, levels, flags, index labels; dtypes may differ)
                (default: the candidates stored in the file, with their dtypes).
            optimizer: proposer for the loaded campaign (default: rebuilt from the file's
                settings with every parameter it was saved with; an ICEE model is checked by its SHA-256).

        Raises:
            CampaignFileError: (a ``ValueError``) unreadable, not a campaign file, a field that
                breaks the schema (named), inconsistent content (a repeated queue entry, an
                edited column spec), another candidate set, or a proposer that encodes
                categorical columns differently from the one the file was saved with.
        """
        data = cfile.read_campaign_file(path)
        where = str(path)
        legacy = data["version"] == 2  # no spec_sha256, no dtypes: read as before, unchecked
        c = data["candidates"]
        file_spec = {k: c.get(k) for k in cfile.SPEC_KEYS}
        if not legacy and cfile.spec_digest(file_spec) != data["spec_sha256"]:
            raise CampaignFileError(f"{where}: the candidates' column spec (names, kinds, dtypes, levels, categorical "
                                    "flags or index labels) was edited: it does not match spec_sha256")
        if optimizer is None:
            optimizer = _rebuild_proposer(data["settings"].get("optimizer", {}), where)
        t = traits(optimizer)
        cfile.check_encoding(c, t.categorical, t.name, where, legacy)
        camp = cls._from_file(data, candidates, optimizer, where)
        if not legacy:
            diff = cfile.spec_difference({k: camp._spec.get(k) for k in cfile.SPEC_KEYS}, file_spec,
                                         dtypes=candidates is None)
            if diff:
                raise CampaignFileError(f"{where}: " + ("the candidate data do not match the column spec: "
                                                        if candidates is None else
                                                        "the candidates given differ from the file's: ") + diff)
        try:
            camp.log = TrialLog.from_records(camp.n, data["trials"], data.get("queue", []))
        except InputError as e:
            raise CampaignFileError(f"{where}: {e}") from None
        try:
            camp.rng.bit_generator.state = data["rng_state"]
        except (KeyError, TypeError, ValueError) as e:
            raise CampaignFileError(f"{where}: field 'rng_state' is malformed: {e}") from None
        camp._revision = data["revision"]
        return camp

    @classmethod
    def _from_file(cls, data: dict, candidates, optimizer, where: str) -> "Campaign":
        """A campaign on the file's candidates (or ``candidates``), checked against its fingerprint."""
        c = data["candidates"]
        given = candidates is not None
        try:
            if not given:
                candidates = cfile.decode_candidates(c)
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
        return camp


def _rebuild_proposer(settings: dict, where: str):
    """The proposer a file's settings describe (registry), or a CampaignFileError saying to pass one."""
    try:
        return registry.proposer_from_settings(settings)
    except (InputError, KeyError, TypeError, ValueError) as e:
        raise CampaignFileError(f"{where}: the optimizer cannot be rebuilt: {e}; pass optimizer= explicitly") from None
