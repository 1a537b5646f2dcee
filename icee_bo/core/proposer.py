"""The proposer interface: what a search method implements for the ask/tell core.

A *proposer* (ICEE or a baseline) is shared and stateless: :meth:`Proposer.prepare` returns
the per-candidate-set state, which the campaign that uses it holds, and
:meth:`Proposer.propose` turns (state, history) into the next candidate indices. One proposer
can therefore serve any number of campaigns, acquisitions and threads.

A proposer declares ``name``, ``d_max`` and ``categorical``; :class:`ProposerBase` gives the
defaults. The core reads them once, through :func:`traits`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from icee_bo.errors import InputError

__all__ = ["Proposer", "ProposerBase", "Traits", "traits", "check_width", "History"]


class Proposer(Protocol):
    """What a search method implements; see :class:`~icee_bo.Optimizer` for an example."""

    name: str
    d_max: int | None
    categorical: bool

    def prepare(self, X: np.ndarray) -> Any:
        """Per-candidate-set state (held by the caller, never stored on the proposer).

        Args:
            X: ``(N, d)`` candidates in the unit cube.

        A proposer with ``categorical = True`` also takes ``prepare(X, cat)``, ``cat`` a ``(d,)``
        bool flag of the columns that hold category codes.
        """

    def propose(self, state: Any, history: "History", q: int, rng: np.random.Generator) -> np.ndarray:
        """Next ``q`` distinct candidate indices, none of them in ``history.excluded``.

        Args:
            state: what :meth:`prepare` returned for this candidate set.
            history: the told points and values, the pending points and the failed points, separately.
            q: how many; rng: the campaign's random stream.

        Returns:
            ``(q,)`` int64 indices.
        """


@dataclass(frozen=True)
class History:
    """What a proposer decides from: positions into the candidate set of ``n`` rows.

    Attributes:
        index: ``(t,)`` told candidates (t >= 1), in the order they were first told.
        y: ``(t,)`` float64 values (replicate means), lower is better.
        pending: ``(p,)`` sorted candidates asked and not yet told (with the earlier picks of the
            same batch): never proposed, and a proposer may condition on them.
        failed: ``(f,)`` sorted candidates marked failed: never a value, never proposed, never pending.
        n: candidates in the set.
    """

    index: np.ndarray
    y: np.ndarray
    pending: np.ndarray
    failed: np.ndarray
    n: int

    @classmethod
    def of(cls, index, y, n: int, pending=(), failed=()) -> "History":
        """A history from sequences (as int64 / float64 arrays)."""
        return cls(np.asarray(index, dtype=np.int64), np.asarray(y, dtype=np.float64),
                   np.unique(np.asarray(pending, dtype=np.int64)), np.unique(np.asarray(failed, dtype=np.int64)), int(n))

    @property
    def excluded(self) -> np.ndarray:
        """``(n,)`` bool: told, pending or failed (what no proposal may contain)."""
        mask = np.zeros(self.n, dtype=bool)
        for part in (self.index, self.pending, self.failed):
            mask[part] = True
        return mask


class ProposerBase:
    """The declared defaults of a proposer: no dimension limit, categories seen as given."""

    name = "proposer"
    d_max: int | None = None
    categorical = False  # True: categorical columns arrive as flagged level codes (prepare(X, cat))


@dataclass(frozen=True)
class Traits:
    """What the core needs to know of a proposer, read once."""

    name: str
    d_max: int | None
    categorical: bool


def traits(proposer) -> Traits:
    """A proposer's declared ``name``, ``d_max`` and ``categorical`` (objects that follow the
    :class:`Proposer` protocol without :class:`ProposerBase` get its defaults)."""
    return Traits(name=str(getattr(proposer, "name", type(proposer).__name__)),
                  d_max=getattr(proposer, "d_max", ProposerBase.d_max),
                  categorical=bool(getattr(proposer, "categorical", ProposerBase.categorical)))


def check_width(t: Traits, d: int) -> None:
    """The one ``d_max`` check: encoded candidates of width ``d`` fit the proposer.

    Raises:
        InputError: ``d > d_max``.
    """
    if t.d_max is not None and d > t.d_max:
        raise InputError(f"candidates encode to d={d} columns, but the model supports at most d_max={t.d_max}")
