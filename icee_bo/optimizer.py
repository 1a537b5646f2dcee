"""ICEE's optimiser: :class:`Optimizer`, a proposer that scores candidates with a pretrained transformer.

The proposer interface is :mod:`icee_bo.core.proposer`; ``minimize`` (:class:`MinimizeMixin`,
:func:`run_minimize`) is a loop of ask and tell on the ask/tell core (:mod:`icee_bo.core.minimize`),
re-exported here with the errors it raises.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from icee_bo.checkpoints import load_model, shipped_model_path
from icee_bo.core.minimize import MinimizeMixin, OptimizationResult, run_minimize
from icee_bo.core.proposer import Proposer
from icee_bo.decision import MODES, CandidateScorer, check_scoring_settings, choose, fantasy_history
from icee_bo.errors import CallbackError, EvaluationError, InputError, OptimizationInterrupted
from icee_bo.model import RANK_ONLY, ICEEModel
from icee_bo.routing import ROUTES, kind_of, route_for, routed_digest

__all__ = ["Proposer", "OptimizationResult", "EvaluationError", "CallbackError", "OptimizationInterrupted",
           "run_minimize", "Optimizer", "MinimizeMixin", "BATCH_SCHEMES"]

BATCH_SCHEMES = ("sample", "fantasy")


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


class Optimizer(MinimizeMixin):
    """ICEE: propose the next candidate with one forward pass of a pretrained transformer.

    The optimiser holds only the model and its settings; the per-candidate-set state
    (:class:`~icee_bo.decision.CandidateScorer`) is returned by :meth:`prepare` and held by
    whoever runs the campaign, so one optimiser serves any number of campaigns.

    Args:
        model: an :class:`ICEEModel`, a checkpoint folder, the name of a shipped model (``"v2"``,
            ``"v3"``), or None for the shipped default, which routes each candidate set to a shipped
            model by its width and categorical columns (:mod:`icee_bo.routing`).
        mode: ``"greedy"`` (argmax of the scores, the default) or ``"sample"`` (draw
            ``a ∝ exp(score)``: for ``acquisition="pi"`` this is the paper's ``p(a | c=1, H) ∝ PI``).
        acquisition: what the scores rank by: ``"pi"`` (the ICEE policy, ``log p(a | c=1, H)``)
            or ``"ei"`` (the model's expected-improvement head, where it has one). Default: the
            route's rule for the shipped default, else the model's own (``model.cfg.acquisition``).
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
            and the best K with the full model (models with a first-stage scorer only; the shipped
            default then routes every set to a model that has one).

    Example:
        >>> from icee_bo import Optimizer
        >>> opt = Optimizer(mode="greedy")
        >>> opt.d_max, [r.model for r in opt.routes]
        (16, ['v10-s27067', 'v10', 'v18', 'v19', 'v3'])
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
        # where the weights came from (None for a model object or the routed default): saved in campaign files
        self.model_path = None if isinstance(model, ICEEModel) else str(model) if model is not None else None
        self.routes = ROUTES if model is None else None
        if model is None:
            models = [load_model(shipped_model_path(r.model), device=device) for r in ROUTES]
        else:
            models = [model if isinstance(model, ICEEModel) else load_model(model, device=device)]
        self.models = tuple(m.to(device).eval() for m in models)
        self.device = str(next(self.models[0].parameters()).device)
        self.acquisition = acquisition if model is None else \
            (self.models[0].cfg.acquisition if acquisition is None else acquisition)
        self._settings = []  # checked once here, per route's model; prepare hands them on unchecked
        for i, m in enumerate(self.models):
            cascade_ok = shortlist is None or m.cfg.screen or self.routes is None
            self._settings.append(check_scoring_settings(m.cfg, chunk, self._acquisition(i), threads,
                                                         shortlist if cascade_ok else None))
        if mode == "sample" and self.acquisition in RANK_ONLY:
            raise InputError(f"acquisition {self.acquisition!r} is a value to rank by, not a log-probability: "
                             f"use mode='greedy'")
        self.chunk, self.threads = self._settings[0].chunk, self._settings[0].threads
        self.shortlist = next((s.shortlist for s in self._settings if s.shortlist is not None), None)
        self.mode, self.batch = mode, batch
        self.d_max = max(m.cfg.d_max for m in self.models)

    @property
    def model(self) -> ICEEModel:
        """The model that decides (an optimiser built on one model; the shipped default has one per route)."""
        if len(self.models) != 1:
            raise AttributeError("the shipped default Optimizer() routes between several models: see .models and "
                                 ".routes, or pick one with Optimizer(model='v10'), 'v3' or 'v2'")
        return self.models[0]

    @property
    def categorical(self) -> bool:
        """Whether the model reads categorical flags (then campaigns encode categories as flagged codes)."""
        return any(m.cfg.categorical for m in self.models)

    @property
    def name(self) -> str:
        acq = self.acquisition or "routed"
        return f"icee-{self.mode}" + ("" if acq == "pi" else f"-{acq}")

    def digest(self) -> str:
        """The SHA-256 of the weights that decide (of every route's, in order, for the shipped default)."""
        from icee_bo.checkpoints import model_digest

        if len(self.models) == 1:
            return model_digest(self.models[0])
        return routed_digest((model_digest(m) for m in self.models), self.routes)

    def _acquisition(self, i: int) -> str:
        if self.acquisition is not None:
            return self.acquisition
        return self.routes[i].acquisition if self.routes is not None else self.models[i].cfg.acquisition

    def route(self, X: np.ndarray, cat=None) -> int:
        """Which of :attr:`models` decides the unit-cube candidates ``X`` with categorical flags ``cat``."""
        if self.routes is None:
            return 0
        return route_for(kind_of(X, cat), self.shortlist is not None, tuple(m.cfg.screen for m in self.models),
                         self.routes)

    @classmethod
    def from_checkpoint(cls, folder: str, **kwargs) -> "Optimizer":
        """An optimiser with the model saved in ``folder`` (e.g. ``runs/my_model`` or ``runs/my_model/best``)."""
        return cls(model=str(folder), **kwargs)

    def prepare(self, X: np.ndarray, cat=None) -> CandidateScorer:
        """Embed the candidates once: ``X`` is ``(N, d)`` in the unit cube, ``cat`` ``(d,)`` bool flags of
        categorical columns (None: none). Returns the campaign's state (it holds the routed model)."""
        X = np.asarray(X, dtype=np.float64)
        inside = (X >= 0.0) & (X <= 1.0)  # NaN is outside too
        if X.ndim != 2 or not inside.all():
            where = f" (column {int(np.nonzero(~inside)[-1][0])} holds values outside it)" if X.ndim == 2 else ""
            raise InputError(f"prepare needs candidates (N, d) in the unit cube [0, 1]^d, got shape {X.shape}{where}; "
                             "a categorical column's codes 0..L-1 are scaled to it too (code / (L - 1))")
        i = self.route(X, cat)
        model = self.models[i]
        p = next(model.parameters())
        flags = None
        if cat is not None and model.cfg.categorical:
            flags = torch.as_tensor(np.asarray(cat, dtype=bool))
        return CandidateScorer(model, torch.as_tensor(X, dtype=p.dtype, device=p.device).unsqueeze(0), cat=flags,
                               settings=self._settings[i])

    def log_scores(self, state: CandidateScorer, index: np.ndarray, y: np.ndarray) -> torch.Tensor:
        """``(N,)`` log-scores of every candidate (``log p(a | c=1, H)`` up to a constant, or ``log EI``)."""
        idx = torch.as_tensor(np.asarray(index), dtype=torch.long).view(1, -1)
        return state.log_scores(idx, torch.as_tensor(np.asarray(y, dtype=np.float64)).view(1, -1))[0]

    def propose(self, state, history, q, rng):
        """See :class:`Proposer`. Pending points are never proposed; with ``batch="fantasy"`` they
        are also fantasised at the incumbent value (failed points are only excluded)."""
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        excl = torch.as_tensor(history.excluded).view(1, -1)
        index, y = history.index, history.y
        if self.batch == "sample" and q > 1:
            # q draws from exp(score) without replacement, whatever the single-point mode
            return choose(self.log_scores(state, index, y).view(1, -1), excl, "sample", gen, q)[0].cpu().numpy()
        hist_i, hist_y = fantasy_history(index, y, history.pending)
        chosen: list[int] = []
        excl = excl.clone()
        for _ in range(q):
            a = int(choose(self.log_scores(state, hist_i, hist_y).view(1, -1), excl, self.mode, gen, 1)[0, 0])
            chosen.append(a)
            excl[0, a] = True
            hist_i, hist_y = fantasy_history(hist_i, hist_y, [a])
        return np.array(chosen, dtype=np.int64)
