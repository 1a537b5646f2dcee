"""Optuna's TPE (``TPESampler`` with its defaults) over a finite candidate set.

Protocol (the benchmark's ``tpe`` method; Optuna is an optional extra, ``pip install icee-bo[optuna]``):

* **Search space.** Each encoded column (the unit cube the campaign hands every proposer) becomes one
  Optuna parameter: a column flagged categorical is a ``CategoricalDistribution`` over its codes; a
  column with at most :data:`GRID_LEVELS` distinct values (a grid or table column) is an
  ``IntDistribution`` over its sorted levels' positions, so TPE sees the grid's own levels in order;
  any other column is a ``FloatDistribution`` over the candidates' range.
* **History.** Every call builds a fresh in-memory study from the told points (the *snapped*
  candidates, never TPE's raw suggestions), so the proposer is stateless like the others. TPE's
  random stream is seeded from the campaign's stream, so a trajectory is reproducible from its seed.
* **Snapping.** TPE's suggestion is mapped to the nearest candidate that is neither evaluated nor
  pending: squared distance over ordered columns (levels at their unit-cube values) plus one per
  categorical mismatch; ties go to the lowest index. For ``q > 1`` each earlier pick of the call is
  added as a RUNNING trial and excluded before the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from icee_bo.errors import InputError
from icee_bo.core.minimize import MinimizeMixin


__all__ = ["TPE", "GRID_LEVELS"]

GRID_LEVELS = 32  # columns with at most this many distinct values are searched over their levels


def _optuna():
    try:
        import optuna
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise InputError("the tpe baseline needs Optuna: pip install 'icee-bo[optuna]'") from e
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass(frozen=True)
class _Space:
    X: np.ndarray  # (N, d) unit-cube candidates
    cat: np.ndarray  # (d,) bool
    levels: tuple  # per column: sorted distinct values (categorical or grid), or None (float)
    codes: np.ndarray  # (N, d) position of each value among its column's levels (0 for float columns)


class TPE(MinimizeMixin):
    """Optuna's ``TPESampler`` (default settings) snapped to the candidate set; see the module docstring.

    Example:
        >>> import numpy as np
        >>> from icee_bo.baselines.tpe import TPE
        >>> X = np.random.default_rng(0).random((64, 2))
        >>> res = TPE().minimize(lambda x: float(((x - 0.5) ** 2).sum()), X, budget=12, seed=0)
        >>> len(set(res.indices.tolist()))
        12
    """

    name = "tpe"
    d_max = None
    categorical = True

    def prepare(self, X: np.ndarray, cat=None) -> _Space:
        """The search space of the candidate set ``X`` ``(N, d)`` with categorical flags ``cat`` ``(d,)``."""
        _optuna()
        X = np.asarray(X, dtype=np.float64)
        cat = np.zeros(X.shape[1], bool) if cat is None else np.asarray(cat, bool)
        levels, codes = [], np.zeros(X.shape, dtype=np.int64)
        for j in range(X.shape[1]):
            u, inv = np.unique(X[:, j], return_inverse=True)
            if cat[j] or len(u) <= GRID_LEVELS:
                levels.append(tuple(u.tolist()))
                codes[:, j] = inv
            else:
                levels.append(None)
        return _Space(X, cat, tuple(levels), codes)

    def _distributions(self, s: _Space) -> dict:
        d = _optuna().distributions
        out = {}
        for j, lv in enumerate(s.levels):
            if lv is None:
                out[f"x{j}"] = d.FloatDistribution(float(s.X[:, j].min()), float(s.X[:, j].max()))
            elif s.cat[j]:
                out[f"x{j}"] = d.CategoricalDistribution(list(range(len(lv))))
            else:
                out[f"x{j}"] = d.IntDistribution(0, max(len(lv) - 1, 0))
        return out

    def _params(self, s: _Space, i: int) -> dict:
        return {f"x{j}": (float(s.X[i, j]) if lv is None else int(s.codes[i, j])) for j, lv in enumerate(s.levels)}

    def _snap(self, s: _Space, params: dict, free: np.ndarray) -> int:
        Xf = s.X[free]
        dist = np.zeros(len(free))
        for j, lv in enumerate(s.levels):
            v = params[f"x{j}"]
            if s.cat[j]:
                dist += s.codes[free, j] != int(v)
            else:
                target = float(v) if lv is None else lv[int(v)]
                dist += (Xf[:, j] - target) ** 2
        return int(free[np.argmin(dist)])

    def propose(self, state: _Space, history, q, rng):
        optuna = _optuna()
        excluded = history.excluded
        if int((~excluded).sum()) < q:
            raise InputError(f"Asked for {q} points but only {int((~excluded).sum())} candidates remain")
        dists = self._distributions(state)
        sampler = optuna.samplers.TPESampler(seed=int(rng.integers(2**31)))
        study = optuna.create_study(sampler=sampler, direction="minimize")
        study.add_trials([optuna.trial.create_trial(params=self._params(state, int(i)), distributions=dists,
                                                    value=float(v)) for i, v in zip(history.index, history.y)])
        # pending points are running trials; failed points are only excluded
        study.add_trials([optuna.trial.create_trial(params=self._params(state, int(i)), distributions=dists,
                                                    state=optuna.trial.TrialState.RUNNING) for i in history.pending])
        picks = []
        for _ in range(q):
            trial = study.ask(fixed_distributions=dists)
            i = self._snap(state, trial.params, np.nonzero(~excluded)[0])
            excluded[i] = True
            picks.append(i)
        return np.asarray(picks, dtype=np.int64)
