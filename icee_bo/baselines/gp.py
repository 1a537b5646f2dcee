"""GP baselines with BoTorch's current defaults, refitted at every step.

``SingleTaskGP`` in float64 on unit-cube inputs (the candidates are scaled by their
bounds before they reach a proposer), BoTorch's default priors and ``Standardize``
outcome transform, ``fit_gpytorch_mll``; the acquisition is maximised exactly over the
unevaluated candidates. BoTorch maximises, so the GP models ``-z``, where ``z`` is ``y``
standardised in float64 by :func:`icee_bo.values.standardize` first (every acquisition
here is invariant to ``y -> a y + b``, and ``Standardize`` alone overflows on values
beyond ~1e154). A fit that fails keeps the default hyperparameters, with a warning;
acquisition values that are not finite raise :class:`~icee_bo.errors.DecisionError`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from botorch.acquisition.analytic import LogExpectedImprovement, LogProbabilityOfImprovement, UpperConfidenceBound
from botorch.exceptions.errors import ModelFittingError
from botorch.exceptions.warnings import InputDataWarning, OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from gpytorch.mlls import ExactMarginalLogLikelihood

from icee_bo.decision import auto_threads, intra_op_threads
from icee_bo.errors import DecisionError, InputError
from icee_bo.core.minimize import MinimizeMixin
from icee_bo.values import standardize

__all__ = ["GPEI", "GPPI", "GPUCB", "GPThompson", "fit_gp"]


def _standardized(y: np.ndarray) -> torch.Tensor:
    """``(t,)`` float64 z-scores of ``y`` (lower is better)."""
    y = torch.as_tensor(np.asarray(y, dtype=np.float64)).view(1, -1)
    return standardize(y, torch.ones_like(y, dtype=torch.bool))[0][0]


def fit_gp(X: torch.Tensor, y: np.ndarray) -> SingleTaskGP:
    """Fit a ``SingleTaskGP`` to ``(X, -z)``, ``z`` the standardised ``y``.

    Args:
        X: ``(t, d)`` float64 unit-cube inputs; y: ``(t,)`` values (lower is better).

    If every fitting attempt fails (``ModelFittingError``, or a non-PSD kernel matrix),
    the GP keeps its default hyperparameters and a ``RuntimeWarning`` says so.
    """
    from linear_operator.utils.errors import NotPSDError

    Y = -_standardized(y).unsqueeze(-1)
    model = SingleTaskGP(X, Y)
    mll = ExactMarginalLogLikelihood(model.likelihood, model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizationWarning)
        warnings.simplefilter("ignore", InputDataWarning)
        try:
            fit_gpytorch_mll(mll)
        except (ModelFittingError, NotPSDError) as e:
            warnings.warn(f"GP hyperparameter fit failed on {len(Y)} points ({type(e).__name__}: {e}); "
                          "using the default hyperparameters for this step", RuntimeWarning, stacklevel=2)
    return model.eval()


class _GPProposer(MinimizeMixin):
    name = "gp"
    d_max = None
    chunk = 4096

    def prepare(self, X: np.ndarray) -> torch.Tensor:
        """The candidates as a float64 tensor: the campaign's state."""
        return torch.as_tensor(X, dtype=torch.float64)

    def acquisition(self, model: SingleTaskGP, z: torch.Tensor):
        """The analytic acquisition of one point (``q = 1``, nothing pending)."""
        raise NotImplementedError

    def batch_acquisition(self, model: SingleTaskGP, z: torch.Tensor, X_train: torch.Tensor, X_pending):
        """BoTorch's Monte-Carlo acquisition for ``q > 1`` or pending points (``X_pending``)."""
        raise NotImplementedError

    def _free(self, excluded) -> np.ndarray:
        return np.nonzero(~np.asarray(excluded))[0]

    def propose(self, state, history, q, rng):
        """One point: the analytic acquisition maximised over the free candidates. Several points,
        or any pending ones: BoTorch's sequential greedy ``optimize_acqf_discrete`` on the MC
        acquisition with the pending points as ``X_pending`` (failed points are only excluded).
        Runs on one thread below 4,096 candidates, as ICEE does (``decision.auto_threads``): extra
        threads gain nothing on small fits and cost most when processes share the cores."""
        with intra_op_threads(auto_threads(history.n)):
            return self._propose(state, history, q, rng)

    def _propose(self, state, history, q, rng):
        index, y, pending = history.index, history.y, history.pending
        model = fit_gp(state[index], y)
        free = self._free(history.excluded)
        if q > 1 or len(pending):
            return self._propose_batch(model, state, index, y, free, pending, q, rng)
        acq = self.acquisition(model, _standardized(y))
        vals = []
        with torch.no_grad():
            for s in range(0, len(free), self.chunk):
                vals.append(acq(state[free[s:s + self.chunk]].unsqueeze(-2)))
        return free[[_argmax_finite(torch.cat(vals), self.name)]]


    def _propose_batch(self, model, state, index, y, free, pending, q, rng) -> np.ndarray:
        from botorch.optim import optimize_acqf_discrete

        X_pending = state[pending] if len(pending) else None
        with torch.random.fork_rng(devices=[]), warnings.catch_warnings():
            warnings.simplefilter("ignore", InputDataWarning)
            torch.manual_seed(int(rng.integers(2**31)))  # the MC samples follow the campaign's stream
            acq = self.batch_acquisition(model, _standardized(y), state[index], X_pending)
            x, vals = optimize_acqf_discrete(acq, q=q, choices=state[free], unique=True)
        if not bool(torch.isfinite(vals).all()):
            raise DecisionError(f"{self.name}: batch acquisition values {vals.tolist()} are not finite; nothing was chosen")
        # the chosen rows are rows of state[free]: map them back to candidate indices
        d2 = torch.cdist(x, state[free])  # (q, F)
        return free[d2.argmin(1).numpy()]


def _argmax_finite(vals: torch.Tensor, name: str) -> int:
    bad = ~torch.isfinite(vals)
    if bool(bad.all()) or bool(torch.isnan(vals).any()):
        raise DecisionError(f"{name}: {int(bad.sum())} of {len(vals)} acquisition values are NaN or infinite; "
                            "nothing was chosen")
    return int(vals.argmax())


class GPEI(_GPProposer):
    """GP with LogExpectedImprovement; ``best_f`` is the best observed (standardised) value.

    Example:
        >>> import numpy as np
        >>> from icee_bo.baselines import GPEI
        >>> X = np.random.default_rng(0).random((64, 2))
        >>> len(GPEI().minimize(lambda x: float(x.sum()), X, budget=5, seed=0).y)
        5
    """

    name = "gp-ei"

    def acquisition(self, model, z):
        return LogExpectedImprovement(model, best_f=float(-z.min()))

    def batch_acquisition(self, model, z, X_train, X_pending):
        from botorch.acquisition.logei import qLogNoisyExpectedImprovement

        return qLogNoisyExpectedImprovement(model, X_baseline=X_train, X_pending=X_pending, prune_baseline=False)


class GPPI(_GPProposer):
    """GP with LogProbabilityOfImprovement at the best observed value."""

    name = "gp-pi"

    def acquisition(self, model, z):
        return LogProbabilityOfImprovement(model, best_f=float(-z.min()))

    def batch_acquisition(self, model, z, X_train, X_pending):
        from botorch.acquisition.monte_carlo import qProbabilityOfImprovement

        return qProbabilityOfImprovement(model, best_f=float(-z.min()), X_pending=X_pending)


class GPUCB(_GPProposer):
    """GP with UpperConfidenceBound (``beta = 2``)."""

    name = "gp-ucb"

    def __init__(self, beta: float = 2.0):
        self.beta = beta

    def acquisition(self, model, z):
        return UpperConfidenceBound(model, beta=self.beta)

    def batch_acquisition(self, model, z, X_train, X_pending):
        from botorch.acquisition.monte_carlo import qUpperConfidenceBound

        return qUpperConfidenceBound(model, beta=self.beta, X_pending=X_pending)


class GPThompson(_GPProposer):
    """GP Thompson sampling: one exact joint posterior draw over the unevaluated candidates,
    or over a random subset of ``max_joint`` of them when there are more."""

    name = "gp-ts"

    def __init__(self, max_joint: int = 2048):
        self.max_joint = max_joint

    def _propose(self, state, history, q, rng):
        """``q`` joint posterior draws; each gives its argmax among the points not yet chosen."""
        model = fit_gp(state[history.index], history.y)
        free = self._free(history.excluded)
        if len(free) > self.max_joint:
            free = np.sort(rng.choice(free, self.max_joint, replace=False))
        seed = int(rng.integers(2**31))
        with torch.no_grad(), torch.random.fork_rng(devices=[]), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.manual_seed(seed)
            draws = model.posterior(state[free]).rsample(torch.Size([q])).view(q, -1)
        chosen: list[int] = []
        for draw in draws:
            draw = draw.clone()
            draw[chosen] = -math.inf
            chosen.append(_argmax_finite(draw, self.name))
        return free[chosen]
