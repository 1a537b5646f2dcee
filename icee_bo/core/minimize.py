"""``minimize``: a loop of ask, evaluate and tell on the ask/tell core.

:func:`run_minimize` adds evaluation, timing, stopping rules and error handling around
:class:`~icee_bo.core.asktell.AskTell`, which owns the random start, the exclusion of
evaluated and pending points, the encoding and the maximisation sign. :class:`MinimizeMixin`
gives a proposer the one-call ``minimize`` / ``maximize`` API.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from icee_bo.candidates import as_candidate_array, as_index_list, to_minimized
from icee_bo.core.asktell import SEED_DEFAULT, AskTell
from icee_bo.core.encoding import LOG_DEFAULT
from icee_bo.core.params import check_int, check_real, is_int
from icee_bo.core.proposer import Proposer, ProposerBase
from icee_bo.errors import CallbackError, DecisionError, EvaluationError, InputError, OptimizationInterrupted

__all__ = ["OptimizationResult", "run_minimize", "MinimizeMixin"]


@dataclass
class OptimizationResult:
    """The history of one ``minimize`` (or ``maximize``) run, in the objective's own sign.

    Attributes:
        indices: ``(t,)`` evaluated candidate indices, in order.
        x: ``(t, d)`` the evaluated candidate rows (original units).
        y: ``(t,)`` values returned by ``f``.
        step_times: ``(t,)`` seconds the method spent deciding each point (0 for the
            initial design), excluding the time spent in ``f``.
        stopped: why the loop ended: ``"budget"``, ``"callback"``, ``"target"``,
            ``"time_limit"``, or ``"error"`` / ``"interrupted"`` (in an exception's ``.result``).
        maximize: True when ``y`` is to be maximised.
    """

    indices: np.ndarray
    x: np.ndarray
    y: np.ndarray
    step_times: np.ndarray
    stopped: str = "budget"
    maximize: bool = False

    def _best(self) -> int:
        if len(self.y) == 0:
            raise InputError("The result has no evaluations yet, so it has no best point")
        return int(np.argmin(to_minimized(self.y, self.maximize)))

    @property
    def best_index(self) -> int:
        """Candidate index of the best value (lowest, or highest when maximising)."""
        return int(self.indices[self._best()])

    @property
    def best_x(self) -> np.ndarray:
        """``(d,)`` row of the best value."""
        return self.x[self._best()]

    @property
    def best_y(self) -> float:
        """The best value found."""
        return float(self.y[self._best()])


def _check_initial(initial_indices, N: int, budget: int) -> list[int]:
    init = as_index_list(initial_indices, "initial_indices")
    if not init:
        raise InputError("initial_indices must not be empty (leave it None for a random start)")
    for i in init:
        if not is_int(i):
            raise InputError(f"initial_indices must be integers, got {i!r}")
    bad = [int(i) for i in init if not 0 <= int(i) < N]
    if bad:
        raise InputError(f"initial_indices {bad} out of range [0, {N - 1}]")
    if len(set(int(i) for i in init)) != len(init):
        dup = sorted({int(i) for i in init if init.count(i) > 1})
        raise InputError(f"initial_indices contain repeats: {dup}")
    if len(init) > budget:
        raise InputError(f"{len(init)} initial_indices exceed the budget {budget}")
    return [int(i) for i in init]


class _Run:
    """The record of one run: evaluated indices, values and decision times."""

    def __init__(self, X: np.ndarray, maximize: bool):
        self.X, self.maximize = X, maximize
        self.index: list[int] = []
        self.ys: list[float] = []
        self.times: list[float] = []

    def result(self, stopped: str) -> OptimizationResult:
        idx = np.array(self.index, dtype=np.int64)
        return OptimizationResult(indices=idx, x=self.X[idx], y=np.array(self.ys, dtype=np.float64),
                                  step_times=np.array(self.times), stopped=stopped, maximize=self.maximize)


def _decide(core: AskTell, run: _Run) -> tuple[int, float]:
    """The next position and the seconds the proposer spent on it (0 for the initial design)."""
    k = len(run.index)
    t0 = time.perf_counter()
    try:
        prop = core.ask_positions(1)
    except (DecisionError, KeyboardInterrupt) as e:
        res = run.result("error" if isinstance(e, DecisionError) else "interrupted")
        if isinstance(e, KeyboardInterrupt):
            raise OptimizationInterrupted(f"interrupted while deciding evaluation {k + 1}; the {k} "
                                          "evaluations made are in .result", res) from e
        e.result = res
        raise
    return prop.positions[0], (time.perf_counter() - t0 if prop.proposed else 0.0)


def _evaluate(f: Callable, a: int, run: _Run, by_index: bool) -> float:
    """``f`` at candidate ``a``, as a finite float (its failures raised with the history so far)."""
    k = len(run.index)
    try:
        value = float(f(a if by_index else run.X[a].copy()))
    except KeyboardInterrupt as e:
        raise OptimizationInterrupted(f"interrupted in f at candidate {a} (evaluation {k + 1}); the {k} "
                                      "earlier evaluations are in .result", run.result("interrupted")) from e
    except Exception as e:
        raise EvaluationError(f"f raised {type(e).__name__} at candidate {a} (evaluation {k + 1}): {e}; "
                              f"the {k} earlier evaluations are in .result", run.result("error")) from e
    if not math.isfinite(value):
        raise EvaluationError(f"f returned {value} at candidate {a} (evaluation {k + 1}); "
                              f"the {k} earlier evaluations are in .result", run.result("error"))
    return value


def _callback_stops(callback: Callable, run: _Run) -> bool:
    k = len(run.index)
    try:
        return bool(callback(run.result("callback")))
    except KeyboardInterrupt as e:
        raise OptimizationInterrupted("interrupted in the callback; every evaluation made is in .result",
                                      run.result("interrupted")) from e
    except Exception as e:
        raise CallbackError(f"the callback raised {type(e).__name__} after evaluation {k}: {e}; "
                            "every evaluation made is in .result", run.result("error")) from e


def run_minimize(
    proposer: Proposer,
    f: Callable,
    candidates,
    budget: int,
    seed: int | None = SEED_DEFAULT,
    initial_indices: Sequence[int] | None = None,
    n_init: int = 1,
    callback: Callable[[OptimizationResult], bool] | None = None,
    target: float | None = None,
    time_limit: float | None = None,
    maximize: bool = False,
    by_index: bool = False,
    progress: bool = False,
    categorical=None,
    log=LOG_DEFAULT,
) -> OptimizationResult:
    """Optimise ``f`` over the candidate rows with ``proposer``: ask, evaluate, tell.

    See :meth:`MinimizeMixin.minimize` for the arguments. Every value (``target``, the
    callback's result, ``EvaluationError.result``) is in ``f``'s own sign.
    """
    X = as_candidate_array(candidates)
    core = AskTell(X, proposer, maximize=maximize, seed=seed, n_init=n_init, log=log, categorical=categorical)
    N = core.n
    if not callable(f):
        raise InputError(f"f must be callable (a function of one candidate row or index), got {f!r}")
    if callback is not None and not callable(callback):
        raise InputError(f"callback must be callable or None, got {callback!r}")
    budget = check_int(budget, "budget", 1, N, what=f"an integer in [1, N={N}]")
    time_limit = check_real(time_limit, "time_limit", positive=True, none_ok=True)
    target = check_real(target, "target", none_ok=True)
    check_int(n_init, "n_init", 1, budget, what=f"an integer in [1, budget={budget}]")
    if initial_indices is not None:
        core.enqueue_positions(_check_initial(initial_indices, N, budget))
    bar = None
    if progress:
        from tqdm import tqdm  # optional: only a progress bar needs it

        bar = tqdm(total=budget, desc=core.traits.name, dynamic_ncols=True)
    try:
        return _loop(core, _Run(X, core.maximize), f, budget, by_index, target, callback, time_limit, bar)
    finally:
        if bar is not None:
            bar.close()


def _loop(core: AskTell, run: _Run, f, budget, by_index, target, callback, time_limit, bar) -> OptimizationResult:
    t_start = time.perf_counter()
    while len(run.index) < budget:
        a, dt = _decide(core, run)
        value = _evaluate(f, a, run, by_index)
        core.tell_position(a, value)
        run.index.append(a)
        run.ys.append(value)
        run.times.append(dt)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=f"{core.best_position()[1]:.6g}")
        if target is not None and to_minimized(value, core.maximize) <= to_minimized(target, core.maximize):
            return run.result("target")
        if callback is not None and _callback_stops(callback, run):
            return run.result("callback")
        if time_limit is not None and time.perf_counter() - t_start > time_limit:
            return run.result("time_limit")
    return run.result("budget")


_MINIMIZE_ARGS = """
        Args:
            f: called with one candidate row (``(d,)`` numpy array), or with its index when
                ``by_index=True`` (e.g. a table look-up), returns a real number.
            candidates: ``(N, d)`` array-like (numpy, torch, nested lists).
            budget: number of evaluations, ``1 <= budget <= N``; no candidate is evaluated twice.
            seed: makes the whole trajectory reproducible (default 0, as a campaign's).
            initial_indices: explicit initial design, evaluated first in this order.
            n_init: random initial points when ``initial_indices`` is None.
            callback: called with the result so far after each evaluation; return True to stop.
            target: stop as soon as a value at least this good is found.
            time_limit: stop after this many seconds of wall-clock.
            by_index: call ``f`` with the candidate's index instead of its row.
            progress: show a tqdm progress bar with the best value so far.
            categorical: positions of columns whose values are unordered labels (compared by
                match/mismatch by a model with categorical inputs; other methods see the values).
            log: columns encoded on a log scale: ``"auto"`` (the default, as a campaign's),
                None, or a list of positions (see :func:`~icee_bo.core.encoding.encode_candidates`).
"""


class MinimizeMixin(ProposerBase):
    """Gives a proposer the one-call ``minimize`` (and ``maximize``) API."""

    def minimize(self, f, candidates, budget: int, seed: int | None = SEED_DEFAULT, initial_indices=None,
                 n_init: int = 1, callback=None, target: float | None = None, time_limit: float | None = None,
                 by_index: bool = False, progress: bool = False, categorical=None,
                 log=LOG_DEFAULT) -> OptimizationResult:
        return run_minimize(self, f, candidates, budget, seed=seed, initial_indices=initial_indices, n_init=n_init,
                            callback=callback, target=target, time_limit=time_limit, by_index=by_index,
                            progress=progress, categorical=categorical, log=log)

    def maximize(self, f, candidates, budget: int, seed: int | None = SEED_DEFAULT, initial_indices=None,
                 n_init: int = 1, callback=None, target: float | None = None, time_limit: float | None = None,
                 by_index: bool = False, progress: bool = False, categorical=None,
                 log=LOG_DEFAULT) -> OptimizationResult:
        return run_minimize(self, f, candidates, budget, seed=seed, initial_indices=initial_indices, n_init=n_init,
                            callback=callback, target=target, time_limit=time_limit, maximize=True, by_index=by_index,
                            progress=progress, categorical=categorical, log=log)

    minimize.__doc__ = """Minimise ``f`` over a discrete candidate set.
""" + _MINIMIZE_ARGS + """
        Returns:
            :class:`OptimizationResult`.

        Raises:
            InputError: (a ``ValueError``) bad candidates, budget, target or initial indices.
            EvaluationError: ``f`` raised or returned NaN/inf; ``.result`` has the history so far.
            CallbackError: the callback raised; ``.result`` has the history so far.
            OptimizationInterrupted: (a ``KeyboardInterrupt``) Ctrl-C; ``.result`` has the history so far.
            DecisionError: the method's scores were not finite; ``.result`` has the history so far.

        Example:
            >>> import numpy as np
            >>> from icee_bo import Optimizer
            >>> X = np.random.default_rng(0).random((256, 2))
            >>> res = Optimizer().minimize(lambda x: float(((x - 0.3) ** 2).sum()), X, budget=20, seed=0)
            >>> len(res.y)
            20
        """
    maximize.__doc__ = """Maximise ``f``; as :meth:`minimize`, with ``target``, the callback's result, the
        result and ``EvaluationError.result`` all in ``f``'s own sign (stop once ``y >= target``).
""" + _MINIMIZE_ARGS
