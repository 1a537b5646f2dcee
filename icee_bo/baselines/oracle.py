"""Oracle baselines: the exact GP posterior under a task's *true* hyperparameters.

On a task drawn from the GP prior, the kernel, lengthscales, output scale and noise that
generated it are known, so the Bayes-optimal posterior is computable in closed form. The
rules here maximise PI, EI, a lower confidence bound, or one joint posterior draw (Thompson
sampling) over the unevaluated candidates. They are the ceiling a learned policy can
approach on that prior, not methods a user could run (nobody knows θ of a real objective).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from icee_bo.errors import InputError
from icee_bo.core.minimize import MinimizeMixin
from icee_bo.priors import exact_expected_improvement, kernel_matrix, posterior_predictive, robust_cholesky

__all__ = ["GPHyperparameters", "OracleGP", "ORACLE_RULES"]

ORACLE_RULES = ("pi", "ei", "ucb", "ts")


@dataclass(frozen=True)
class GPHyperparameters:
    """The true hyperparameters of one GP task.

    Attributes:
        x: ``(N, d)`` the task's candidates in the coordinates the kernel was evaluated on.
        lengthscale: ``(d,)``; outputscale, noise_std: floats; kernel: index into
            :data:`icee_bo.priors.gp.KERNELS`.
    """

    x: np.ndarray
    lengthscale: np.ndarray
    outputscale: float
    noise_std: float
    kernel: int


class OracleGP(MinimizeMixin):
    """Exact-posterior acquisition with known hyperparameters (see the module docstring).

    Args:
        hyper: the task's :class:`GPHyperparameters`.
        rule: ``"pi"``, ``"ei"``, ``"ucb"`` (minimise ``mean - beta * sd``) or ``"ts"``.
        beta: the confidence multiplier of ``"ucb"``.
    """

    d_max = None

    def __init__(self, hyper: GPHyperparameters, rule: str = "ei", beta: float = 2.0):
        if rule not in ORACLE_RULES:
            raise InputError(f"rule must be one of {ORACLE_RULES}, got {rule!r}")
        self.hyper, self.rule, self.beta = hyper, rule, beta
        self.name = f"oracle-{rule}"

    def prepare(self, X: np.ndarray) -> torch.Tensor:
        """The task's own coordinates (the unit-cube rescaling of ``X`` is not the kernel's input)."""
        if X.shape != self.hyper.x.shape:
            raise InputError(f"{self.name} was built for candidates of shape {self.hyper.x.shape}, got {X.shape}")
        return torch.as_tensor(self.hyper.x, dtype=torch.float64)

    def _args(self):
        h = self.hyper
        return (torch.as_tensor(h.lengthscale, dtype=torch.float64).view(1, -1), torch.tensor([h.outputscale]),
                torch.tensor([h.kernel]), torch.tensor([h.noise_std]))

    def propose(self, state, history, q, rng):
        if q != 1:
            raise InputError(f"{self.name} proposes one point at a time, got {q=}")
        index, y = history.index, history.y
        free = np.nonzero(~history.excluded)[0]
        xh = state[index].unsqueeze(0)
        yh = torch.as_tensor(y).view(1, -1)
        mu = 0.0  # the prior's mean: gp-prior tasks are zero-mean draws (no output warp)
        ls, os_, kern, noise = self._args()
        if self.rule == "ts":
            return free[[self._thompson(state, xh, yh - mu, free, rng)]]
        mean, var = posterior_predictive(xh, yh - mu, torch.ones_like(yh, dtype=torch.bool), state[free].unsqueeze(0),
                                         ls, os_, kern, noise)
        if self.rule == "ucb":
            score = -(mean - self.beta * var.sqrt())
        else:
            pi, ei = exact_expected_improvement(mean, var, torch.tensor([y.min() - mu]))
            score = pi if self.rule == "pi" else ei
        return free[[int(score[0].argmax())]]

    def _thompson(self, state, xh, yh, free, rng) -> int:
        ls, os_, kern, noise = self._args()
        h = self.hyper
        Khh = kernel_matrix(xh, xh, ls, os_, kern)[0] + (h.noise_std**2 + 1e-6 * h.outputscale) * torch.eye(xh.shape[1], dtype=torch.float64)
        xf = state[free].unsqueeze(0)
        Kfh = kernel_matrix(xf, xh, ls, os_, kern)[0]
        A = torch.linalg.solve(Khh, Kfh.T)  # (t, F)
        mean = (A.T @ yh[0]).view(-1)
        cov = kernel_matrix(xf, xf, ls, os_, kern)[0] - Kfh @ A
        L = robust_cholesky(cov.unsqueeze(0))[0]
        z = torch.as_tensor(rng.standard_normal(len(free)), dtype=torch.float64)
        draw = mean + L @ z
        return int(draw.argmin())
