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

__all__ = ["Proposer", "ProposerBase", "Traits", "traits", "check_width", "pending_of"]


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

    def propose(self, state: Any, index: np.ndarray, y: np.ndarray, excluded: np.ndarray, q: int,
                rng: np.random.Generator, pending: np.ndarray | None = None) -> np.ndarray:
        """Next ``q`` distinct candidate indices.

        Args:
            state: what :meth:`prepare` returned for this candidate set.
            index: ``(t,)`` evaluated indices (t >= 1); y: ``(t,)`` float64 values (lower is better);
            excluded: ``(N,)`` bool, True for evaluated, pending and failed candidates (never proposed);
            q: how many; rng: the campaign's random stream;
            pending: ``(p,)`` sorted indices asked and not yet told (failed ones are not pending:
                they are excluded, and no value is imagined for them); None: every excluded
                candidate not in ``index`` (for callers that track no failures).

        Returns:
            ``(q,)`` int64 indices, none of them excluded.
        """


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


def pending_of(excluded, index, pending) -> np.ndarray:
    """The pending indices a proposer conditions on: ``pending``, or (None) every excluded, unevaluated one."""
    if pending is None:
        return np.setdiff1d(np.nonzero(np.asarray(excluded))[0], index)
    return np.asarray(pending, dtype=np.int64)
