"""Trial states and the trial log of one campaign.

A candidate position is, at any time, in one :class:`TrialState`: *queued* (enqueued, asked
before any proposal), *pending* (asked and running), *complete* (told at least once),
*failed* (never proposed again, never a value) or *released* (given back: free again). The
:class:`TrialLog` holds the trials in the order they ended (pending ones where they were
asked) and the queue; it checks nothing but its own consistency: the ask/tell core
(:mod:`icee_bo.core.asktell`) validates what callers pass.
"""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass

import numpy as np

from icee_bo.errors import InputError

__all__ = ["TrialState", "Trial", "TrialLog", "mean_of"]


class TrialState(str, enum.Enum):
    """The state of a candidate's trial; the value is the word a campaign file uses."""

    QUEUED = "queued"
    PENDING = "pending"
    COMPLETE = "told"
    FAILED = "failed"
    RELEASED = "released"


# the states a campaign file stores in "trials" (the queue is stored apart; released trials are gone)
STORED_STATES = (TrialState.PENDING, TrialState.COMPLETE, TrialState.FAILED)


@dataclass
class Trial:
    """One trial: a candidate position, its state, its value (complete trials), and when it was
    asked (None for a tell that was never asked) and ended (POSIX seconds)."""

    index: int
    state: TrialState
    value: float | None = None
    asked_at: float | None = None
    told_at: float | None = None

    def to_dict(self) -> dict:
        """The trial as a campaign file stores it."""
        out = asdict(self)
        out["status"] = self.state.value
        del out["state"]
        return {k: out[k] for k in ("index", "status", "value", "asked_at", "told_at")}

    @classmethod
    def from_dict(cls, d: dict) -> "Trial":
        return cls(index=d["index"], state=TrialState(d["status"]), value=d["value"], asked_at=d["asked_at"],
                   told_at=d["told_at"])


def mean_of(values) -> float:
    """The mean of finite values, without overflow (two -1e308 tells average to -1e308, not -inf)."""
    with np.errstate(over="ignore"):
        m = float(np.mean(values))
    if math.isfinite(m):
        return m
    scale = max(abs(v) for v in values)
    return float(np.mean(np.asarray(values, dtype=np.float64) / scale)) * scale


class TrialLog:
    """The trials of a campaign over ``n`` candidate positions, and its queue."""

    def __init__(self, n: int):
        self.n = n
        self.trials: list[Trial] = []  # in the order they ended; pending ones where they were asked
        self.queue: list[int] = []  # enqueued positions, asked before any proposal
        self._pending: dict[int, Trial] = {}
        self._failed: set[int] = set()

    # -- queries -------------------------------------------------------------------------
    def with_state(self, state: TrialState) -> list[int]:
        """Positions whose trial is in ``state`` (complete: once per tell), in log order."""
        if state is TrialState.QUEUED:
            return list(self.queue)
        return [t.index for t in self.trials if t.state is state]

    def state_of(self, p: int) -> TrialState | None:
        """The state of position ``p`` (None: free, never asked or released)."""
        if p in self._pending:
            return TrialState.PENDING
        if p in self._failed:
            return TrialState.FAILED
        if any(t.index == p for t in self.trials):
            return TrialState.COMPLETE
        return TrialState.QUEUED if p in self.queue else None

    def is_failed(self, p: int) -> bool:
        return p in self._failed

    def excluded(self) -> np.ndarray:
        """``(n,)`` bool: True for every position with a trial (complete, pending or failed)."""
        out = np.zeros(self.n, dtype=bool)
        out[[t.index for t in self.trials]] = True
        return out

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique told positions (first-tell order) and the mean of their values."""
        sums: dict[int, list[float]] = {}
        for t in self.trials:
            if t.state is TrialState.COMPLETE:
                sums.setdefault(t.index, []).append(t.value)
        return np.array(list(sums), dtype=np.int64), np.array([mean_of(v) for v in sums.values()])

    def told(self) -> list[Trial]:
        """The complete trials, one per tell, in order."""
        return [t for t in self.trials if t.state is TrialState.COMPLETE]

    # -- changes -------------------------------------------------------------------------
    def enqueue(self, positions: list[int]) -> None:
        self.queue += positions

    def ask(self, positions: list[int], now: float) -> None:
        """The positions become pending (and leave the queue)."""
        for p in positions:
            t = Trial(int(p), TrialState.PENDING, asked_at=now)
            self.trials.append(t)
            self._pending[t.index] = t
        chosen = set(positions)
        self.queue = [i for i in self.queue if i not in chosen]

    def tell(self, p: int, value: float, now: float) -> None:
        """A value for ``p``: its pending trial completes (moved to the end), else a new complete trial."""
        t = self._pending.pop(p, None)
        if t is None:
            t = Trial(p, TrialState.COMPLETE, value, None, now)
        else:
            self.trials.remove(t)
            t.state, t.value, t.told_at = TrialState.COMPLETE, value, now
        self.trials.append(t)

    def end_pending(self, p: int, state: TrialState, now: float) -> Trial:
        """End ``p``'s pending trial as failed (kept, moved to the end) or released (dropped).

        Raises:
            InputError: ``p`` is not pending.
        """
        t = self._pending.pop(p, None)
        if t is None:
            what = {TrialState.FAILED: "fail", TrialState.RELEASED: "be released"}[state]
            raise InputError(f"candidate {p} is not pending (pending: {self.with_state(TrialState.PENDING)[:10]}), "
                             f"so it cannot {what}")
        self.trials.remove(t)
        t.state = state
        if state is TrialState.FAILED:
            t.told_at = now
            self.trials.append(t)
            self._failed.add(p)
        return t

    # -- records ---------------------------------------------------------------------------
    def to_records(self) -> tuple[list[dict], list[int]]:
        """The trials and the queue as a campaign file stores them."""
        return [t.to_dict() for t in self.trials], list(self.queue)

    @classmethod
    def from_records(cls, n: int, trials: list[dict], queue: list[int]) -> "TrialLog":
        """A log from a file's records, checked for consistency.

        Raises:
            InputError: an index out of range, a value that does not fit its status, or a
                candidate pending or failed twice, or told while pending.
        """
        log = cls(n)
        seen_pending, told = set(), set()
        for k, d in enumerate(trials):
            if d["index"] >= n:
                raise InputError(f"trials[{k}].index {d['index']} is not in [0, {n - 1}]")
            complete = d["status"] == TrialState.COMPLETE.value
            if complete != (d["value"] is not None) or (d["value"] is not None and not math.isfinite(d["value"])):
                raise InputError(f"trials[{k}] has status {d['status']!r} with value {d['value']!r}")
            if not complete and (d["index"] in told or d["index"] in seen_pending):
                raise InputError(f"trials[{k}]: index {d['index']} is {d['status']} but was already told or pending")
            if complete and d["index"] in seen_pending:
                raise InputError(f"trials[{k}]: index {d['index']} is told while still pending")
            (told if complete else seen_pending).add(d["index"])
            t = Trial.from_dict(d)
            log.trials.append(t)
            if t.state is TrialState.PENDING:
                log._pending[t.index] = t
            elif t.state is TrialState.FAILED:
                log._failed.add(t.index)
        for i in queue:
            if i >= n:
                raise InputError(f"queue index {i} is not in [0, {n - 1}]")
        log.queue = list(queue)
        return log
