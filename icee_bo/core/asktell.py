"""The one ask/tell loop: the only owner of a campaign's loop state and of its validation.

:class:`AskTell` holds the encoded candidates (:class:`~icee_bo.core.encoding.CandidateEncoder`),
the trial log (:mod:`icee_bo.core.trials`), the random stream and the proposer's
per-candidate-set state. It takes candidate *positions* (0..N-1); labels, files and export are
added by :class:`~icee_bo.Campaign`, evaluation and stopping rules by ``minimize``
(:mod:`icee_bo.core.minimize`). The maximisation sign is converted here, once
(:func:`~icee_bo.candidates.to_minimized`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from icee_bo.candidates import as_index_list, to_minimized
from icee_bo.core.encoding import LOG_DEFAULT, CandidateEncoder
from icee_bo.core.params import check_bool, check_int, is_int
from icee_bo.core.proposer import History, check_width, traits
from icee_bo.core.trials import TrialLog, TrialState
from icee_bo.errors import DecisionError, InputError

__all__ = ["AskTell", "Proposal", "SEED_DEFAULT"]

_UNPREPARED = object()  # no state yet (None is a state: RandomSearch's)
SEED_DEFAULT = 0  # the one default seed of campaigns and minimize: a run is reproducible unless told otherwise


@dataclass(frozen=True)
class Proposal:
    """Positions chosen by :meth:`AskTell.ask_positions`, and whether the proposer ran for them."""

    positions: list[int]
    proposed: bool


class AskTell:
    """Ask/tell over an encoded candidate set, by position.

    Args:
        candidates: ``(N, d)`` array-like or a pandas DataFrame, encoded by
            :class:`~icee_bo.core.encoding.CandidateEncoder` (with ``log`` and ``categorical``;
            categories as flagged codes for a proposer that declares ``categorical``).
        proposer: a :class:`~icee_bo.core.proposer.Proposer` (its ``d_max`` bounds the encoded width).
        maximize: maximise the told values instead of minimising them.
        seed: seed of the random stream (non-negative integer or None).
        n_init: points proposed at random before the first value is told.

    Raises:
        InputError: a bad ``maximize``, ``seed`` or ``n_init``, candidates that cannot be
            encoded, or more encoded columns than ``d_max``.
    """

    def __init__(self, candidates, proposer, maximize: bool = False, seed: int | None = SEED_DEFAULT, n_init: int = 1,
                 log=LOG_DEFAULT, categorical=None):
        self.seed = check_int(seed, "seed", lo=0, none_ok=True)
        self.n_init = check_int(n_init, "n_init", lo=1)
        self.maximize = check_bool(maximize, "maximize")
        self.traits = traits(proposer)
        self.encoder = CandidateEncoder(candidates, log, categorical, codes=self.traits.categorical)
        check_width(self.traits, self.encoder.X.shape[1])
        self.optimizer = proposer
        self.rng = np.random.default_rng(self.seed)
        self.log = TrialLog(self.encoder.n)
        self._state = _UNPREPARED  # the proposer's state for this candidate set, made at the first proposal

    @property
    def n(self) -> int:
        """Number of candidates."""
        return self.encoder.n

    @property
    def X(self) -> np.ndarray:
        """``(N, d)`` the encoded candidates."""
        return self.encoder.X

    @property
    def cat(self) -> np.ndarray:
        """``(d,)`` bool categorical flags of the encoded columns."""
        return self.encoder.cat

    @property
    def pending(self) -> list[int]:
        """Positions asked and not yet told, failed or released."""
        return self.log.with_state(TrialState.PENDING)

    @property
    def failed(self) -> list[int]:
        """Positions marked failed: never proposed again, never counted as a value."""
        return self.log.with_state(TrialState.FAILED)

    def best_position(self) -> tuple[int, float] | None:
        """The best position by mean told value and that mean, or None before the first tell."""
        idx, mean = self.log.means()
        if len(idx) == 0:
            return None
        k = int(np.argmin(to_minimized(mean, self.maximize)))
        return int(idx[k]), float(mean[k])

    # -- validation of positions -------------------------------------------------------
    def check_position(self, index, hint: str = "") -> int:
        """``index`` as a position in ``[0, N-1]``.

        Raises:
            InputError: not an integer, or out of range (``hint`` is added to the message).
        """
        if not is_int(index):
            raise InputError(f"index must be an integer candidate position, got {index!r}")
        if not 0 <= int(index) < self.n:
            raise InputError(f"index {index} is not in the candidate set [0, {self.n - 1}]{hint}")
        return int(index)

    def check_enqueue(self, positions: list[int]) -> list[int]:
        """The positions, if none is repeated, enqueued, evaluated, pending or failed.

        Raises:
            InputError: naming the first that is.
        """
        words = {TrialState.COMPLETE: "evaluated", TrialState.QUEUED: "enqueued"}
        new: list[int] = []
        for p in positions:
            state = TrialState.QUEUED if p in new else self.log.state_of(p)
            if state is not None:
                raise InputError(f"candidate {p} cannot be enqueued: it is already {words.get(state, state.value)}")
            new.append(p)
        return new

    # -- ask / tell by position --------------------------------------------------------
    def enqueue_positions(self, indices) -> None:
        """Have the next asks return these positions first, in order (an explicit initial design)."""
        self.log.enqueue(self.check_enqueue([self.check_position(i) for i in as_index_list(indices, "enqueue's indices")]))

    def ask_positions(self, q: int = 1) -> Proposal:
        """``q`` new positions, made pending: enqueued first, then random until ``n_init`` points
        are told or pending, then the proposer's.

        Raises:
            InputError: ``q < 1`` or more points than remain free.
            DecisionError: the proposer's scores were not finite, or it proposed an excluded point
                (nothing becomes pending).
        """
        q = check_int(q, "q", lo=1)
        chosen, proposed = self._choose(q)
        self.log.ask(chosen, time.time())
        return Proposal(chosen, proposed)

    def _choose(self, q: int) -> tuple[list[int], bool]:
        idx, mean = self.log.means()
        excluded = self.log.excluded()  # told, pending and failed
        free = int((~excluded).sum())
        if q > free:
            raise InputError(f"Asked for {q} points but only {free} candidates are neither evaluated, pending nor failed")
        chosen = [i for i in self.log.queue if not excluded[i]][:q]
        excluded[chosen] = True
        # random until n_init points are told or pending; and while nothing is told, the
        # policy has nothing to condition on, so the whole batch is random
        left = q - len(chosen)
        n_pending = len(self.pending)
        n_random = left if len(idx) == 0 else min(left, max(0, self.n_init - len(idx) - n_pending - len(chosen)))
        if n_random:
            pick = self.rng.choice(np.nonzero(~excluded)[0], size=n_random, replace=False).tolist()
            chosen += pick
            excluded[pick] = True
        proposed = q - len(chosen) > 0
        if proposed:
            chosen += self._propose(idx, to_minimized(mean, self.maximize), excluded, chosen, q - len(chosen))
        return chosen, proposed

    def _propose(self, idx, y, excluded, chosen: list[int], q: int) -> list[int]:
        if self._state is _UNPREPARED:
            U, cat = self.encoder.unit, self.encoder.cat
            self._state = self.optimizer.prepare(U, cat) if cat.any() else self.optimizer.prepare(U)
        # pending: asked and not told (and this batch's picks so far); failed points are
        # excluded but never pending, so no proposer fantasises a value for them
        history = History.of(idx, y, len(excluded), pending=np.setdiff1d(np.array(self.pending + chosen, dtype=np.int64), idx),
                             failed=self.failed)
        new = [int(a) for a in self.optimizer.propose(self._state, history, q, self.rng)]
        if len(set(new)) != len(new) or excluded[new].any():
            raise DecisionError(f"{self.traits.name} proposed {new}, which repeats an evaluated, pending, "
                                "failed or already chosen candidate")
        return new

    def tell_position(self, p: int, value) -> None:
        """Record ``value`` for position ``p`` (checked); a repeated tell is a replicate.

        Raises:
            InputError: ``value`` not a finite real number, or ``p`` failed; nothing is recorded then.
        """
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"value must be a real number within float range, got {value!r}"[:300]) from None
        if not math.isfinite(v):
            raise InputError(f"value must be finite, got {value!r} for index {p}")
        if self.log.is_failed(p):
            raise InputError(f"candidate {p} was marked failed; it takes no value")
        self.log.tell(p, v, time.time())

    def fail_position(self, p: int) -> None:
        """Position ``p``'s pending trial failed (an error if it is not pending)."""
        self.log.end_pending(p, TrialState.FAILED, time.time())

    def release_position(self, p: int) -> None:
        """Give pending position ``p`` back to the pool (an error if it is not pending)."""
        self.log.end_pending(p, TrialState.RELEASED, time.time())
