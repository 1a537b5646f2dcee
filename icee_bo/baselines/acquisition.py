"""The ICEE-to-BoTorch adapter: the learned policy as a BoTorch ``AcquisitionFunction``.

``ICEEAcquisition`` scores rows (in the candidate set's original units) with the
optimiser's log-scores (``log p(a | c=1, H)`` up to a constant, or ``log EI``), so
``botorch.optim.optimize_acqf_discrete`` picks the same point as ``Optimizer(mode="greedy")``
in a campaign or ``minimize`` on the same candidates: rows are encoded by the same
:class:`~icee_bo.core.encoding.CandidateEncoder` (the log rule, categorical codes and flags,
the unit cube). A candidate's score does not depend on the other candidates, so any row can be
scored, not only rows of the set (a categorical column's value must be one of its levels); the
set fixes the encoding and the history.
Pending points (``X_pending``, set by ``optimize_acqf_discrete`` for ``q > 1``) join the
history at the incumbent value, as in ``Optimizer(batch="fantasy")``.
"""

from __future__ import annotations

import numpy as np
import torch
from botorch.acquisition import AcquisitionFunction

from icee_bo.core.encoding import LOG_DEFAULT, CandidateEncoder
from icee_bo.core.proposer import check_width, traits
from icee_bo.decision import fantasy_history
from icee_bo.errors import InputError

__all__ = ["ICEEAcquisition"]


class ICEEAcquisition(AcquisitionFunction):
    """ICEE scores as an acquisition function.

    Args:
        optimizer: an :class:`~icee_bo.Optimizer` (not modified; it may serve other campaigns).
        candidates: ``(N, d)`` the candidate set, in original units.
        index: ``(t,)`` evaluated candidate indices; y: ``(t,)`` their values (lower is better).
        X_pending: ``(p, d)`` points asked but not yet evaluated (original units), or None.
        categorical: positions of columns whose values are unordered labels; log: log-scaled
            columns (default ``"auto"``); both as in ``minimize`` and :class:`~icee_bo.Campaign`.

    ``forward`` takes ``(b, 1, d)`` rows (original units) and returns ``(b,)`` scores.

    Example:
        >>> from botorch.optim import optimize_acqf_discrete  # doctest: +SKIP
        >>> acq = ICEEAcquisition(Optimizer(), X, index, y)  # doctest: +SKIP
        >>> x, _ = optimize_acqf_discrete(acq, q=4, choices=torch.as_tensor(X[free]))  # doctest: +SKIP
    """

    def __init__(self, optimizer, candidates, index, y, X_pending=None, categorical=None, log=LOG_DEFAULT):
        super().__init__(model=None)
        self.optimizer = optimizer
        t = traits(optimizer)
        self._enc = CandidateEncoder(candidates, log, categorical, codes=t.categorical)
        if self._enc.spec["kind"] != "array":
            raise InputError("ICEEAcquisition takes array candidates (BoTorch scores numeric rows)")
        check_width(t, self._enc.X.shape[1])
        n = self._enc.n
        index = np.asarray(index, dtype=np.int64)
        y = np.asarray(y, dtype=np.float64)
        if index.ndim != 1 or index.shape != y.shape or len(index) == 0:
            raise InputError(f"index and y must be non-empty 1-D arrays of equal length, got {index.shape} and {y.shape}")
        if index.min() < 0 or index.max() >= n:
            raise InputError(f"index must lie in [0, {n - 1}], got values {index.min()}..{index.max()}")
        self._hist_x = self._enc.unit[index]
        self._y = y
        self.X_pending = None
        if X_pending is not None:
            self.set_X_pending(X_pending)

    def _unit(self, X: torch.Tensor) -> np.ndarray:
        return self._enc.encode_rows(X.detach().cpu().double().numpy().reshape(-1, X.shape[-1]))

    def forward(self, X: torch.Tensor) -> torch.Tensor:
        if X.ndim != 3 or X.shape[-2] != 1:
            raise InputError(f"ICEEAcquisition scores one point per t-batch: expected (b, 1, d), got {tuple(X.shape)}")
        pending = np.zeros((0, self._enc.X.shape[1])) if self.X_pending is None else self._unit(self.X_pending)
        hx, hy = fantasy_history(self._hist_x, self._y, pending)
        cat = self._enc.cat
        scorer = self.optimizer.prepare(self._unit(X), cat) if cat.any() else self.optimizer.prepare(self._unit(X))
        scores = scorer.log_scores_at(torch.as_tensor(hx).unsqueeze(0), torch.as_tensor(hy).unsqueeze(0))[0]
        return scores.to(X)
