"""The optimiser: ``minimize`` is a loop of :meth:`Campaign.ask` and :meth:`Campaign.tell`.

A *proposer* (ICEE or a baseline) is shared and stateless: :meth:`Proposer.prepare`
returns the per-candidate-set state, which the campaign that uses it holds, and
:meth:`Proposer.propose` turns (state, history) into the next candidate indices. One
proposer can therefore serve any number of campaigns, acquisitions and threads.
:func:`run_minimize` adds evaluation, timing, stopping rules and error handling around
the campaign; the campaign owns the random start, the exclusion of evaluated and pending
points, and the maximisation sign (converted once, at its boundary).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

import numpy as np
import torch

from icee_bo.candidates import as_candidate_array, as_index_list, to_minimized
from icee_bo.checkpoints import load_model
from icee_bo.decision import MODES, CandidateScorer, _is_int, check_scoring_settings, choose, fantasy_history
from icee_bo.errors import CallbackError, DecisionError, EvaluationError, InputError, OptimizationInterrupted
from icee_bo.model import ICEEModel

__all__ = ["Proposer", "OptimizationResult", "EvaluationError", "CallbackError", "OptimizationInterrupted",
           "run_minimize", "Optimizer", "MinimizeMixin", "BATCH_SCHEMES"]

BATCH_SCHEMES = ("sample", "fantasy")


class Proposer(Protocol):
    """What a search method implements; see :class:`Optimizer` for an example."""

    name: str
    d_max: int | None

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


def _is_real(v) -> bool:
    """A real number (int or float), not a bool or a string."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _check_device(device) -> torch.device:
    """``device`` as a torch device this build can use (an ``InputError`` naming it otherwise)."""
    try:
        dev = torch.device(device)
    except (TypeError, ValueError, RuntimeError):
        raise InputError(f"device must be a torch device such as 'cpu' or 'cuda:0', got {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device {device!r}: this torch build has no usable CUDA device "
                         f"(torch {torch.__version__}, CUDA {torch.version.cuda}); use device='cpu'")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise InputError(f"device {device!r}: only {torch.cuda.device_count()} CUDA device(s) are visible")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise InputError(f"device {device!r}: MPS is not available on this machine; use device='cpu'")
    return dev


def _pending(excluded, index, pending) -> np.ndarray:
    """The pending indices a proposer conditions on: ``pending``, or (None) every excluded, unevaluated one."""
    if pending is None:
        return np.setdiff1d(np.nonzero(np.asarray(excluded))[0], index)
    return np.asarray(pending, dtype=np.int64)


def _check_initial(initial_indices, N: int, budget: int) -> list[int]:
    init = as_index_list(initial_indices, "initial_indices")
    if not init:
        raise InputError("initial_indices must not be empty (leave it None for a random start)")
    for i in init:
        if not _is_int(i):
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


def run_minimize(
    proposer: Proposer,
    f: Callable,
    candidates,
    budget: int,
    seed: int | None = None,
    initial_indices: Sequence[int] | None = None,
    n_init: int = 1,
    callback: Callable[[OptimizationResult], bool] | None = None,
    target: float | None = None,
    time_limit: float | None = None,
    maximize: bool = False,
    by_index: bool = False,
    progress: bool = False,
    categorical=None,
) -> OptimizationResult:
    """Optimise ``f`` over the candidate rows with ``proposer``: ask, evaluate, tell.

    See :meth:`MinimizeMixin.minimize` for the arguments. Every value (``target``, the
    callback's result, ``EvaluationError.result``) is in ``f``'s own sign.
    """
    from icee_bo.campaign import Campaign

    X = as_candidate_array(candidates, getattr(proposer, "d_max", None))
    N = X.shape[0]
    if not callable(f):
        raise InputError(f"f must be callable (a function of one candidate row or index), got {f!r}")
    if callback is not None and not callable(callback):
        raise InputError(f"callback must be callable or None, got {callback!r}")
    if not _is_int(budget) or not 1 <= budget <= N:
        raise InputError(f"budget must be an integer in [1, N={N}], got {budget!r}")
    if time_limit is not None and not (_is_real(time_limit) and time_limit > 0):
        raise InputError(f"time_limit must be positive seconds (a number), got {time_limit!r}")
    if target is not None and not (_is_real(target) and math.isfinite(float(target))):
        raise InputError(f"target must be a finite number, got {target!r}")
    if not _is_int(n_init) or not 1 <= n_init <= budget:
        raise InputError(f"n_init must be an integer in [1, budget={budget}], got {n_init!r}")
    camp = Campaign(X, maximize=maximize, seed=seed, optimizer=proposer, n_init=n_init, log=None, categorical=categorical)
    if initial_indices is not None:
        camp.enqueue(_check_initial(initial_indices, N, budget))
    index: list[int] = []
    ys: list[float] = []
    times: list[float] = []

    def result(stopped: str) -> OptimizationResult:
        idx = np.array(index, dtype=np.int64)
        return OptimizationResult(indices=idx, x=X[idx], y=np.array(ys, dtype=np.float64),
                                  step_times=np.array(times), stopped=stopped, maximize=bool(maximize))

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=budget, desc=getattr(proposer, "name", "minimize"), dynamic_ncols=True)
    t_start = time.perf_counter()
    stopped = "budget"
    try:
        while len(index) < budget:
            k = len(index)
            t0 = time.perf_counter()
            try:
                a, proposed = camp._ask_one()
            except (DecisionError, KeyboardInterrupt) as e:
                res = result("error" if isinstance(e, DecisionError) else "interrupted")
                if isinstance(e, KeyboardInterrupt):
                    raise OptimizationInterrupted(f"interrupted while deciding evaluation {k + 1}; the {k} "
                                                  "evaluations made are in .result", res) from e
                e.result = res
                raise
            dt = time.perf_counter() - t0 if proposed else 0.0
            try:
                value = float(f(a if by_index else X[a].copy()))
            except KeyboardInterrupt as e:
                raise OptimizationInterrupted(f"interrupted in f at candidate {a} (evaluation {k + 1}); the {k} "
                                              "earlier evaluations are in .result", result("interrupted")) from e
            except Exception as e:
                raise EvaluationError(f"f raised {type(e).__name__} at candidate {a} (evaluation {k + 1}): {e}; "
                                      f"the {k} earlier evaluations are in .result", result("error")) from e
            if not math.isfinite(value):
                raise EvaluationError(f"f returned {value} at candidate {a} (evaluation {k + 1}); "
                                      f"the {k} earlier evaluations are in .result", result("error"))
            camp.tell(a, value)
            index.append(a)
            ys.append(value)
            times.append(dt)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(best=f"{camp.best.value:.6g}")
            if target is not None and to_minimized(value, maximize) <= to_minimized(float(target), maximize):
                stopped = "target"
                break
            if callback is not None:
                try:
                    stop = callback(result("callback"))
                except KeyboardInterrupt as e:
                    raise OptimizationInterrupted("interrupted in the callback; every evaluation made is in .result",
                                                  result("interrupted")) from e
                except Exception as e:
                    raise CallbackError(f"the callback raised {type(e).__name__} after evaluation {k + 1}: {e}; "
                                        "every evaluation made is in .result", result("error")) from e
                if stop:
                    stopped = "callback"
                    break
            if time_limit is not None and time.perf_counter() - t_start > time_limit:
                stopped = "time_limit"
                break
    finally:
        if bar is not None:
            bar.close()
    return result(stopped)


class MinimizeMixin:
    """Gives a proposer the one-call ``minimize`` (and ``maximize``) API."""

    def minimize(self, f, candidates, budget: int, seed: int | None = None, initial_indices=None, n_init: int = 1,
                 callback=None, target: float | None = None, time_limit: float | None = None,
                 by_index: bool = False, progress: bool = False, categorical=None) -> OptimizationResult:
        """Minimise ``f`` over a discrete candidate set.

        Args:
            f: called with one candidate row (``(d,)`` numpy array), or with its index when
                ``by_index=True`` (e.g. a table look-up), returns a real number.
            candidates: ``(N, d)`` array-like (numpy, torch, nested lists).
            budget: number of evaluations, ``1 <= budget <= N``; no candidate is evaluated twice.
            seed: makes the whole trajectory reproducible.
            initial_indices: explicit initial design, evaluated first in this order.
            n_init: random initial points when ``initial_indices`` is None.
            callback: called with the result so far after each evaluation; return True to stop.
            target: stop as soon as a value at least this good is found.
            time_limit: stop after this many seconds of wall-clock.
            by_index: call ``f`` with the candidate's index instead of its row.
            progress: show a tqdm progress bar with the best value so far.
            categorical: positions of columns whose values are unordered labels (compared by
                match/mismatch by a model with categorical inputs; other methods see the values).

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
        return run_minimize(self, f, candidates, budget, seed=seed, initial_indices=initial_indices, n_init=n_init,
                            callback=callback, target=target, time_limit=time_limit, by_index=by_index,
                            progress=progress, categorical=categorical)

    def maximize(self, f, candidates, budget: int, seed: int | None = None, initial_indices=None, n_init: int = 1,
                 callback=None, target: float | None = None, time_limit: float | None = None,
                 by_index: bool = False, progress: bool = False, categorical=None) -> OptimizationResult:
        """Maximise ``f``; as :meth:`minimize`, with ``target``, the callback's result, the
        result and ``EvaluationError.result`` all in ``f``'s own sign (stop once ``y >= target``)."""
        return run_minimize(self, f, candidates, budget, seed=seed, initial_indices=initial_indices, n_init=n_init,
                            callback=callback, target=target, time_limit=time_limit, maximize=True, by_index=by_index,
                            progress=progress, categorical=categorical)


class Optimizer(MinimizeMixin):
    """ICEE: propose the next candidate with one forward pass of a pretrained transformer.

    The optimiser holds only the model and its settings; the per-candidate-set state
    (:class:`~icee_bo.decision.CandidateScorer`) is returned by :meth:`prepare` and held by
    whoever runs the campaign, so one optimiser serves any number of campaigns.

    Args:
        model: an :class:`ICEEModel`, a checkpoint folder, or None for the shipped default.
        mode: ``"greedy"`` (argmax of the scores, the default) or ``"sample"`` (draw
            ``a ∝ exp(score)``: for ``acquisition="pi"`` this is the paper's ``p(a | c=1, H) ∝ PI``).
        acquisition: what the scores rank by: ``"pi"`` (the ICEE policy, ``log p(a | c=1, H)``)
            or ``"ei"`` (the model's expected-improvement head, where it has one). Default: the
            model's own recommended rule (``model.cfg.acquisition``).
        batch: how ``q > 1`` points are proposed: ``"sample"`` (the default: draw q points
            from the scores' distribution without replacement, in either mode) or ``"fantasy"``
            (choose one point at a time in ``mode``, conditioning on each chosen or pending point
            with the incumbent value imputed).
        device: torch device for the model.
        chunk: candidates scored per forward pass (memory bound for large N), a positive integer.
        threads: intra-op threads per decision: ``"auto"`` (the default: one thread below
            :data:`~icee_bo.decision.THREADS_LARGE_N` candidates, where more threads only add
            overhead and suffer most from contention, torch's thread count above), an integer, or None
            (leave torch's setting alone).
        shortlist: the cascade (:class:`~icee_bo.decision.CandidateScorer`): None scores every
            candidate with the full model; an integer K scores all with the model's first stage
            and the best K with the full model (models with a first-stage scorer only).

    Example:
        >>> from icee_bo import Optimizer
        >>> opt = Optimizer(mode="greedy")
        >>> opt.d_max
        16
    """

    def __init__(self, model: ICEEModel | str | None = None, mode: str = "greedy", acquisition: str | None = None,
                 batch: str = "sample", device: str = "cpu", chunk: int = 16384, threads: int | str | None = "auto",
                 shortlist: int | None = None):
        if mode not in MODES:
            raise InputError(f"mode must be one of {MODES}, got {mode!r}")
        if batch not in BATCH_SCHEMES:
            raise InputError(f"batch must be one of {BATCH_SCHEMES}, got {batch!r}")
        if not (model is None or isinstance(model, (ICEEModel, str, os.PathLike))):
            raise InputError(f"model must be an ICEEModel, a checkpoint folder (str or path) or None for the shipped "
                             f"model, got {type(model).__name__} {model!r}"[:300])
        _check_device(device)
        # where the weights came from (None for a model object): saved in campaign files
        self.model_path = None if isinstance(model, ICEEModel) else str(model) if model is not None else None
        self.model = model if isinstance(model, ICEEModel) else load_model(model, device=device)
        self.model = self.model.to(device).eval()
        acquisition = self.model.cfg.acquisition if acquisition is None else acquisition
        self.chunk, self.acquisition, self.threads, self.shortlist = check_scoring_settings(
            self.model.cfg, chunk, acquisition, threads, shortlist)
        self.mode, self.batch = mode, batch
        self.d_max = self.model.cfg.d_max

    @property
    def categorical(self) -> bool:
        """Whether the model reads categorical flags (then campaigns encode categories as flagged codes)."""
        return self.model.cfg.categorical

    @property
    def name(self) -> str:
        return f"icee-{self.mode}" + ("" if self.acquisition == "pi" else f"-{self.acquisition}")

    @classmethod
    def from_checkpoint(cls, folder: str, **kwargs) -> "Optimizer":
        """An optimiser with the model saved in ``folder`` (e.g. ``runs/my_model`` or ``runs/my_model/best``)."""
        return cls(model=str(folder), **kwargs)

    def prepare(self, X: np.ndarray, cat=None) -> CandidateScorer:
        """Embed the candidates once: ``X`` is ``(N, d)`` in the unit cube, ``cat`` ``(d,)`` bool flags of
        categorical columns (None: none). Returns the campaign's state."""
        p = next(self.model.parameters())
        return CandidateScorer(self.model, torch.as_tensor(X, dtype=p.dtype, device=p.device).unsqueeze(0),
                               chunk=self.chunk, acquisition=self.acquisition, threads=self.threads,
                               cat=None if cat is None else torch.as_tensor(np.asarray(cat, dtype=bool)),
                               shortlist=self.shortlist)

    def log_scores(self, state: CandidateScorer, index: np.ndarray, y: np.ndarray) -> torch.Tensor:
        """``(N,)`` log-scores of every candidate (``log p(a | c=1, H)`` up to a constant, or ``log EI``)."""
        idx = torch.as_tensor(np.asarray(index), dtype=torch.long).view(1, -1)
        return state.log_scores(idx, torch.as_tensor(np.asarray(y, dtype=np.float64)).view(1, -1))[0]

    def propose(self, state, index, y, excluded, q, rng, pending=None):
        """See :class:`Proposer`. Pending points are never proposed; with ``batch="fantasy"`` they
        are also fantasised at the incumbent value (failed points are only excluded)."""
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        excl = torch.as_tensor(np.asarray(excluded, dtype=bool)).view(1, -1)
        index = np.asarray(index, dtype=np.int64)
        y = np.asarray(y, dtype=np.float64)
        if self.batch == "sample" and q > 1:
            # q draws from exp(score) without replacement, whatever the single-point mode
            return choose(self.log_scores(state, index, y).view(1, -1), excl, "sample", gen, q)[0].numpy()
        pending = _pending(excluded, index, pending)
        hist_i, hist_y = fantasy_history(index, y, pending)
        chosen: list[int] = []
        excl = excl.clone()
        for _ in range(q):
            a = int(choose(self.log_scores(state, hist_i, hist_y).view(1, -1), excl, self.mode, gen, 1)[0, 0])
            chosen.append(a)
            excl[0, a] = True
            hist_i, hist_y = fantasy_history(hist_i, hist_y, [a])
        return np.array(chosen, dtype=np.int64)
