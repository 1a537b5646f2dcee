"""ICEE inside Optuna: :class:`ICEESampler`, a stateless ``optuna.samplers.BaseSampler``.

Every decision is rebuilt from the study's trials, so any number of processes that share one
storage (SQLite or PostgreSQL through ``RDBStorage``, ``JournalStorage``, the gRPC proxy) cooperate
with no state of their own.

How a decision is made (``sample_relative``):

* **Space.** The relative search space is Optuna's intersection of the completed trials' spaces
  (parameters with a single choice are constants and left out). Each parameter is one coordinate
  of the unit cube: a float is linear or log-scaled over ``[low, high]``; an integer is placed at
  its grid position (``step``, or log-scaled when ``log=True``); a categorical is a code column
  flagged categorical (choice ``i`` of ``L`` at ``i / (L - 1)``), compared by match/mismatch by a model with
  categorical inputs and read as that coordinate by one without (the shipped default's v10 route).
* **Candidates.** A scrambled Sobol set of ``n_candidates`` points (fresh each decision), plus, if
  ``n_local > 0``, Gaussian perturbations around each of the ``n_best`` best trials at each radius in
  ``radii``; or every point of the space when it is discrete with at most ``n_candidates`` points.
  Each point is rounded to what the distributions can produce.
* **History and trial states.** COMPLETE trials are the history (values negated for
  ``direction="maximize"``). RUNNING trials with a known point are pending: the model never proposes
  them and, with the optimiser's batch rule, treats them as it treats pending campaign points.
  FAIL trials are never a value and their points are never proposed again. PRUNED and WAITING
  trials are ignored (their last reported value is not a final value).
* **No two running trials share a point.** Trial numbers come from the storage, so they order
  concurrent trials. A trial waits (up to ``pending_timeout`` seconds) for the point of every
  RUNNING trial with a lower number that has not chosen yet, then chooses with those points pending,
  and writes its point to the storage (system attribute ``icee:point``) before returning. Lower
  numbers never wait for higher ones, so there is no deadlock; a trial whose worker died before
  choosing delays others by at most ``pending_timeout``.
* **Startup.** Until ``n_startup_trials`` trials are complete, and for parameters outside the
  relative space (conditional or dynamic spaces), the ``independent_sampler`` (default
  ``RandomSampler``) samples, as Optuna's own samplers do. Distinctness is guaranteed from the first
  relative decision on; a discrete space sampled independently may repeat a point.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    import optuna
    from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution
    from optuna.samplers import BaseSampler, RandomSampler
    from optuna.search_space import IntersectionSearchSpace
    from optuna.trial import FrozenTrial, TrialState
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("icee_bo.integrations.optuna needs Optuna: pip install 'icee-bo[optuna]'") from e

from icee_bo.core.proposer import History
from icee_bo.errors import InputError

__all__ = ["ICEESampler", "POINT_ATTR"]

POINT_ATTR = "icee:point"


@dataclass(frozen=True)
class _Coord:
    """One parameter as a unit-cube coordinate."""

    name: str
    dist: BaseDistribution

    @property
    def categorical(self) -> bool:
        return isinstance(self.dist, CategoricalDistribution)

    def levels(self) -> int | None:
        """Number of values a discrete parameter can take (None: continuous)."""
        d = self.dist
        if isinstance(d, CategoricalDistribution):
            return len(d.choices)
        if isinstance(d, IntDistribution):
            return (d.high - d.low) // d.step + 1 if not d.log else d.high - d.low + 1
        if isinstance(d, FloatDistribution) and d.step is not None:
            return int(round((d.high - d.low) / d.step)) + 1
        return None

    def _bounds(self) -> tuple[float, float]:
        lo, hi = float(self.dist.low), float(self.dist.high)
        return (math.log(lo), math.log(hi)) if self.dist.log else (lo, hi)

    def to_unit(self, internal: np.ndarray) -> np.ndarray:
        """Internal values (Optuna's representation: floats, or a categorical's choice index) to coordinates."""
        v = np.asarray(internal, dtype=np.float64)
        if self.categorical:  # the choice index i as i / (L - 1): codes are coordinates of the unit cube too
            return v / max(len(self.dist.choices) - 1, 1)
        lo, hi = self._bounds()
        v = np.log(v) if self.dist.log else v
        return np.zeros_like(v) if hi == lo else (v - lo) / (hi - lo)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Coordinates to the nearest internal values the distribution can produce."""
        d = self.dist
        if self.categorical:
            top = max(len(d.choices) - 1, 1)
            return np.clip(np.rint(np.asarray(u, dtype=np.float64) * top), 0, len(d.choices) - 1)
        lo, hi = self._bounds()
        v = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        v = np.exp(v) if d.log else v
        step = d.step if not d.log else (1 if isinstance(d, IntDistribution) else None)
        if step is not None:
            v = d.low + np.rint((v - d.low) / step) * step
        return np.clip(v, float(d.low), float(d.high))

    def external(self, internal: float) -> Any:
        d = self.dist
        if isinstance(d, CategoricalDistribution):
            return d.to_external_repr(int(internal))
        if isinstance(d, IntDistribution):
            return int(round(internal))
        return float(internal)


class ICEESampler(BaseSampler):
    """An Optuna sampler whose relative decisions are ICEE's; see the module docstring.

    Args:
        optimizer: an :class:`icee_bo.Optimizer` (default ``Optimizer()``, the shipped model).
        n_candidates: Sobol candidates per decision. The default, 256, sits in the range of candidate
            counts the models were trained on (128-320); measured through Optuna (5 seeds,
            ``benchmarks/results/optuna/mix.md``) against 1,024 Sobol points plus 288 local ones, it
            had 0.34x the regret on 2-8-D functions and 0.40-0.48x on HPOBench at 25-50 trials (FCNet:
            0.59x at 25, 10x at 50), and asks in about half the time.
        n_best, radii, n_local: local candidates: ``n_local`` points at each radius (standard
            deviation in the unit cube) around each of the ``n_best`` best trials (default none: they
            raised the regret 2x on the same benchmark, except late on FCNet).
        n_startup_trials: completed trials before the first relative decision (at least 1).
        independent_sampler: samples the startup trials and the parameters outside the relative
            space (default ``RandomSampler(seed)``).
        pending_timeout: seconds a trial waits for lower-numbered running trials to choose.
        seed: makes a sequential study reproducible (each trial's stream is ``(seed, number)``).

    Example:
        >>> import optuna
        >>> from icee_bo.integrations.optuna import ICEESampler
        >>> optuna.logging.set_verbosity(optuna.logging.WARNING)
        >>> study = optuna.create_study(sampler=ICEESampler(seed=0))
        >>> study.optimize(lambda t: (t.suggest_float("x", -2, 2) - 0.5) ** 2, n_trials=15)
        >>> study.best_value < 0.05
        True
    """

    def __init__(self, optimizer=None, n_candidates: int = 256, n_best: int = 3, radii=(0.01, 0.05, 0.15),
                 n_local: int = 0, n_startup_trials: int = 1, independent_sampler: BaseSampler | None = None,
                 pending_timeout: float = 5.0, seed: int | None = None):
        from icee_bo.decision import _is_int

        for name, v, lo in (("n_candidates", n_candidates, 1), ("n_best", n_best, 0), ("n_local", n_local, 0),
                            ("n_startup_trials", n_startup_trials, 1)):
            if not _is_int(v) or v < lo:
                raise InputError(f"ICEESampler: {name} must be an integer >= {lo}, got {v!r}")
        if seed is not None and (not _is_int(seed) or seed < 0):
            raise InputError(f"ICEESampler: seed must be None or a non-negative integer, got {seed!r}")
        radii = tuple(float(r) for r in radii)
        if any(not (r > 0 and math.isfinite(r)) for r in radii):
            raise InputError(f"ICEESampler: radii must be positive and finite, got {radii}")
        if not (isinstance(pending_timeout, (int, float)) and pending_timeout >= 0):
            raise InputError(f"ICEESampler: pending_timeout must be a number >= 0, got {pending_timeout!r}")
        if optimizer is None:
            from icee_bo.optimizer import Optimizer

            optimizer = Optimizer()
        if not hasattr(optimizer, "prepare") or not hasattr(optimizer, "propose"):
            raise InputError(f"ICEESampler: optimizer must be an icee_bo proposer (e.g. Optimizer()), got {optimizer!r}")
        self.optimizer = optimizer
        self.n_candidates, self.n_best, self.radii, self.n_local = n_candidates, n_best, radii, n_local
        self.n_startup_trials, self.pending_timeout, self.seed = n_startup_trials, float(pending_timeout), seed
        self._independent = independent_sampler or RandomSampler(seed=seed)
        self._space = IntersectionSearchSpace()
        self._rng = np.random.default_rng(seed)
        self._warned: set[str] = set()

    # --- Optuna's sampler interface ---------------------------------------------------------------
    def reseed_rng(self) -> None:
        self._rng = np.random.default_rng()
        self._independent.reseed_rng()

    def infer_relative_search_space(self, study, trial: FrozenTrial) -> dict[str, BaseDistribution]:
        if len(study.directions) > 1:
            raise InputError("ICEESampler supports single-objective studies only; this study has "
                             f"{len(study.directions)} objectives")
        space = {n: d for n, d in self._space.calculate(study).items() if not d.single()}
        d_max = getattr(self.optimizer, "d_max", None)
        if d_max is not None and len(space) > d_max:
            raise InputError(f"ICEESampler: the search space has {len(space)} parameters but the model takes at "
                             f"most {d_max} (d_max); use a model with a larger d_max or fewer parameters")
        if any(isinstance(d, CategoricalDistribution) for d in space.values()) and \
                not getattr(self.optimizer, "categorical", False):
            raise InputError("ICEESampler: the space has categorical parameters but the optimizer's model has no "
                             "categorical inputs; use a model with categorical = true (the shipped default has them)")
        return space

    def sample_independent(self, study, trial, param_name, param_distribution):
        space = self._space.calculate(study)
        if space and param_name not in space and param_name not in self._warned:
            self._warned.add(param_name)
            warnings.warn(f"ICEESampler: parameter {param_name!r} is outside the relative search space (it is "
                          "conditional, or its distribution changed between trials); it is sampled by "
                          f"{type(self._independent).__name__}", RuntimeWarning, stacklevel=2)
        return self._independent.sample_independent(study, trial, param_name, param_distribution)

    def sample_relative(self, study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]) -> dict[str, Any]:
        if not search_space:
            return {}
        coords = [_Coord(n, search_space[n]) for n in sorted(search_space)]
        # the relative space is the intersection over the completed trials, so they all hold it
        # (the cached read: the snapshot below is the one storage round trip of a decision)
        if len(study._get_trials(deepcopy=False, states=(TrialState.COMPLETE,), use_cache=True)) < self.n_startup_trials:
            return {}
        rng = np.random.default_rng([self.seed, trial.number]) if self.seed is not None else self._rng
        trials, pending = self._snapshot(study, trial, coords)
        complete = [t for t in trials if t.state == TrialState.COMPLETE and _has(t, coords)]
        failed = _points([t for t in trials if t.state == TrialState.FAIL and _has(t, coords)], coords)
        sign = -1.0 if study.direction == optuna.study.StudyDirection.MAXIMIZE else 1.0
        hist = _points(complete, coords)
        y = sign * np.array([float(t.value) for t in complete])
        cand = self._candidates(coords, hist, y, rng)
        U, index, pend = _pool(coords, hist, pending, failed, cand)
        cat = np.array([c.categorical for c in coords])
        state = self.optimizer.prepare(U, cat) if cat.any() else self.optimizer.prepare(U)
        i = int(self.optimizer.propose(state, History.of(index, y, len(U), pending=pend), 1, rng)[0])
        internal = {c.name: float(c.from_unit(U[i, j])) for j, c in enumerate(coords)}
        study._storage.set_trial_system_attr(trial._trial_id, POINT_ATTR, json.dumps(internal))
        return {c.name: c.external(internal[c.name]) for c in coords}

    # --- helpers ------------------------------------------------------------------------------------
    def _snapshot(self, study, trial: FrozenTrial, coords) -> tuple[list, list[np.ndarray]]:
        """All trials, read once after every lower-numbered RUNNING trial has chosen its point (or the
        wait timed out), and the points of the other RUNNING trials in that same read."""
        names = {c.name for c in coords}
        deadline = time.monotonic() + self.pending_timeout
        while True:
            trials = study._get_trials(deepcopy=False, use_cache=False)
            points, waiting = [], False
            for t in trials:
                if t.state != TrialState.RUNNING or t.number == trial.number:
                    continue
                internal = json.loads(t.system_attrs[POINT_ATTR]) if POINT_ATTR in t.system_attrs else None
                if internal is not None and set(internal) == names:
                    points.append(np.array([c.to_unit(internal[c.name]) for c in coords]))
                elif _has(t, coords):
                    points.append(_points([t], coords)[0])
                elif t.number < trial.number:
                    waiting = True
            if not waiting or time.monotonic() >= deadline:
                return trials, points
            time.sleep(0.02)

    def _candidates(self, coords, hist: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        import torch

        d = len(coords)
        sizes = [c.levels() for c in coords]
        if all(s is not None for s in sizes) and math.prod(sizes) <= self.n_candidates:
            grids = [np.arange(s) / max(s - 1, 1) for s in sizes]
            return np.stack(np.meshgrid(*grids, indexing="ij"), -1).reshape(-1, d)
        sobol = torch.quasirandom.SobolEngine(d, scramble=True, seed=int(rng.integers(2**31)))
        parts = [sobol.draw(self.n_candidates).double().numpy()]
        cat = np.array([c.categorical for c in coords])
        n_levels = np.array([s or 1 for s in sizes], dtype=float)
        codes_to_unit = lambda C: np.column_stack([coords[j].to_unit(C[:, k]) for k, j in enumerate(np.nonzero(cat)[0])])
        if cat.any():
            parts[0][:, cat] = codes_to_unit(np.floor(parts[0][:, cat] * n_levels[cat]))
        if self.n_best and self.n_local and len(hist):
            for b in hist[np.argsort(y, kind="stable")[: self.n_best]]:
                for r in self.radii:
                    p = b + r * rng.standard_normal((self.n_local, d))
                    flip = rng.random((self.n_local, d)) < r  # categorical: change level with probability r
                    if cat.any():
                        other = codes_to_unit(rng.integers(0, n_levels[cat].astype(int), (self.n_local, cat.sum())))
                        p[:, cat] = np.where(flip[:, cat], other, b[cat])
                    parts.append(p)
        return np.concatenate(parts)


def _has(t: FrozenTrial, coords) -> bool:
    return all(c.name in t.params and t.distributions.get(c.name) == c.dist for c in coords)


def _points(trials: list, coords) -> np.ndarray:
    """``(len(trials), d)`` unit-cube coordinates of the trials' parameters."""
    internal = np.array([[c.dist.to_internal_repr(t.params[c.name]) for c in coords] for t in trials],
                        dtype=np.float64).reshape(len(trials), len(coords))
    return np.column_stack([c.to_unit(internal[:, j]) for j, c in enumerate(coords)]) if len(trials) else internal


def _pool(coords, hist, pending, failed, cand):
    """The candidate rows: history first, then pending, then new points (rounded to the distributions,
    deduplicated, with history, pending and failed points removed). Returns ``(U, index, pending)``."""
    def rounded(P):
        P = np.asarray(P, dtype=np.float64).reshape(-1, len(coords))
        return np.column_stack([c.to_unit(c.from_unit(P[:, j])) for j, c in enumerate(coords)]) if len(P) else P

    hist, pend, fail, new = rounded(hist), rounded(pending), rounded(failed), rounded(cand)
    known = {r.tobytes() for r in np.concatenate([hist, pend, fail])}
    _, first = np.unique(new, axis=0, return_index=True)
    new = new[np.sort(first)]
    new = new[[r.tobytes() not in known for r in new]]
    if len(new) == 0:
        raise InputError("ICEESampler: every point of the search space has been tried or is running")
    U = np.concatenate([hist, pend, new])
    return U, np.arange(len(hist)), np.arange(len(hist), len(hist) + len(pend))
