"""Behaviour policies that collect training trajectories, each with known probabilities.

Every policy is an ε-mixture of uniform (over the unevaluated candidates) and a base
policy; ε is drawn per trajectory. Base policies:

* ``uniform``: uniform random;
* ``incumbent``: a softmax of ``-||x - x_best||^2 / (2 σ^2 d)`` around the current best
  point. It depends only on the observed history, so the history stays an unbiased
  sample of the GP posterior;
* ``oracle``: a softmax of ``-f / τ`` over the remaining candidates. It peeks at ``f``
  (the paper's ε-greedy oracle), which biases the history.

The probability of every action taken is recorded, as ICEE's weighted objective needs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from icee_bo.priors import TaskBatch
from icee_bo.errors import ConfigError

__all__ = ["PolicyConfig", "Trajectories", "rollout", "BASE_POLICIES"]

BASE_POLICIES = ("uniform", "incumbent", "oracle")


@dataclass(frozen=True)
class PolicyConfig:
    """Mixture of behaviour policies.

    Attributes:
        weights: probability of each base policy in :data:`BASE_POLICIES` per trajectory.
        epsilon_range: ε (uniform share) drawn uniformly in this range per trajectory.
        sigma_range: ``incumbent`` width, log-uniform (relative to ``sqrt(d)``).
        temperature_range: ``oracle`` temperature on standardised ``f``, log-uniform.
    """

    weights: tuple[float, float, float] = (0.3, 0.7, 0.0)
    epsilon_range: tuple[float, float] = (0.0, 1.0)
    sigma_range: tuple[float, float] = (0.02, 0.3)
    temperature_range: tuple[float, float] = (0.05, 1.0)

    def __post_init__(self) -> None:
        if len(self.weights) != len(BASE_POLICIES) or min(self.weights) < 0 or sum(self.weights) <= 0:
            raise ConfigError(
                f"weights must be {len(BASE_POLICIES)} non-negative numbers for {BASE_POLICIES}, "
                f"got {self.weights}"
            )
        lo, hi = self.epsilon_range
        if not 0.0 <= lo <= hi <= 1.0:
            raise ConfigError(f"epsilon_range must satisfy 0 <= low <= high <= 1, got {self.epsilon_range}")
        for name in ("sigma_range", "temperature_range"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"{name} must satisfy 0 < low <= high, got {(lo, hi)}")


@dataclass
class Trajectories:
    """B trajectories of T evaluations.

    Attributes:
        index: ``(B, T)`` int64 chosen candidates, all distinct within a row.
        prob: ``(B, T)`` float32 probability the behaviour policy gave each choice.
        n_remaining: ``(B, T)`` int64 unevaluated candidates before each choice.
        y: ``(B, T)`` float32 observed values of the choices.
    """

    index: torch.Tensor
    prob: torch.Tensor
    n_remaining: torch.Tensor
    y: torch.Tensor


def _log_uniform(lo: float, hi: float, n: int, gen: torch.Generator) -> torch.Tensor:
    return torch.exp(math.log(lo) + torch.rand(n, generator=gen) * (math.log(hi) - math.log(lo)))


def rollout(tasks: TaskBatch, cfg: PolicyConfig, T: int, gen: torch.Generator) -> Trajectories:
    """Run the behaviour-policy mixture for T steps on every task, vectorised over B.

    Args:
        tasks: B tasks over N candidates, ``N >= T``.
        cfg: the policy mixture.
        T: trajectory length.
        gen: random stream.

    Returns:
        :class:`Trajectories` of shape ``(B, T)``.
    """
    x, f, y = tasks.x, tasks.f, tasks.y
    B, N, _ = x.shape
    if T > N:
        raise ConfigError(f"Trajectory length {T=} exceeds the number of candidates {N=}")
    kind = torch.multinomial(torch.tensor(cfg.weights, dtype=torch.float32), B, replacement=True, generator=gen)
    eps = cfg.epsilon_range[0] + torch.rand(B, generator=gen) * (cfg.epsilon_range[1] - cfg.epsilon_range[0])
    sigma = _log_uniform(*cfg.sigma_range, B, gen) * tasks.d.float().sqrt()
    tau = _log_uniform(*cfg.temperature_range, B, gen)
    f_std = (f - f.mean(1, keepdim=True)) / f.std(1, keepdim=True).clamp_min(1e-9)
    oracle_logits = -f_std / tau.unsqueeze(1)  # (B, N), fixed over time
    evaluated = torch.zeros(B, N, dtype=torch.bool)
    index = torch.empty(B, T, dtype=torch.long)
    prob = torch.empty(B, T)
    best = torch.full((B,), float("inf"))
    best_x = torch.zeros_like(x[:, 0])
    rows = torch.arange(B)
    for t in range(T):
        remaining = (~evaluated).float()
        uniform = remaining / remaining.sum(1, keepdim=True)
        dist2 = (x - best_x.unsqueeze(1)).square().sum(-1)  # (B, N)
        inc_logits = -dist2 / (2 * sigma.square().unsqueeze(1))
        logits = torch.where((kind == 1).unsqueeze(1), inc_logits, oracle_logits)
        logits = logits.masked_fill(evaluated, -math.inf)
        base = torch.softmax(logits, dim=1)
        use_uniform = (kind == 0) | ((kind == 1) & torch.isinf(best))  # incumbent needs one point
        base = torch.where(use_uniform.unsqueeze(1), uniform, base)
        p = eps.unsqueeze(1) * uniform + (1 - eps.unsqueeze(1)) * base
        p = p.masked_fill(evaluated, 0.0)
        a = torch.multinomial(p, 1, generator=gen).squeeze(1)
        index[:, t] = a
        prob[:, t] = p[rows, a] / p.sum(1)
        evaluated[rows, a] = True
        ya = y[rows, a]
        better = ya < best
        best = torch.where(better, ya, best)
        best_x = torch.where(better.unsqueeze(1), x[rows, a], best_x)
    n_remaining = N - torch.arange(T).unsqueeze(0).expand(B, T)
    return Trajectories(index=index, prob=prob.clamp(min=1e-12, max=1.0), n_remaining=n_remaining, y=y.gather(1, index))
