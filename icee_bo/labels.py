"""Return-to-go labels and importance weights: the one place they are computed.

ICEE treats each evaluation as a one-step episode. The cross-episode return-to-go of
evaluation k is ``c_k = 1`` if it improves on every earlier value, else 0. Training
(both objectives) and inference (which conditions on ``c = 1``) use these functions.
"""

from __future__ import annotations

import torch
from icee_bo.errors import InputError

__all__ = ["return_to_go", "improvement_targets", "importance_weights", "running_min"]


def running_min(y: torch.Tensor) -> torch.Tensor:
    """Exclusive running minimum: ``out[..., k] = min_{j<k} y[..., j]`` (``+inf`` at k=0).

    Args:
        y: ``(..., T)`` values in evaluation order.

    Returns:
        ``(..., T)`` tensor of the same dtype.
    """
    inclusive = torch.cummin(y, dim=-1).values
    inf = torch.full_like(y[..., :1], float("inf"))
    return torch.cat([inf, inclusive[..., :-1]], dim=-1)


def return_to_go(y: torch.Tensor) -> torch.Tensor:
    """Cross-episode return-to-go ``c_k = 1[y_k < min_{j<k} y_j]``.

    The first evaluation always improves on the empty history, so ``c_0 = 1``.

    Args:
        y: ``(..., T)`` values in evaluation order (lower is better).

    Returns:
        ``(..., T)`` int64 labels in {0, 1}.
    """
    return (y < running_min(y)).long()


def improvement_targets(y_all: torch.Tensor, incumbent: torch.Tensor) -> torch.Tensor:
    """Counterfactual return-to-go of every candidate: ``1[y(a) < incumbent]``.

    This is the label that evaluation ``a`` would receive if it were taken next, so it
    is ``return_to_go`` applied to every possible next action at once.

    Args:
        y_all: ``(..., N)`` observed value of every candidate.
        incumbent: ``(...)`` best value in the history (``min_{j<t} y_j``).

    Returns:
        ``(..., N)`` float32 labels in {0, 1}.
    """
    return (y_all < incumbent.unsqueeze(-1)).float()


def importance_weights(behaviour_prob: torch.Tensor, n_remaining: torch.Tensor) -> torch.Tensor:
    """Weights ``U(a) / π(a)`` that turn behaviour-policy data into uniform-action data.

    ``U`` is uniform over the candidates not yet evaluated, ``U(a) = 1 / n_remaining``.
    With these weights, ``E_{a~π}[w(a) g(a)] = E_{a~U}[g(a)]`` for any ``g``, so the
    weighted log-likelihood has the same optimum as if actions had been uniform, and the
    learned ``p(a | c, H)`` is not pulled towards the policy that collected the data.

    Args:
        behaviour_prob: ``(...)`` probability π(a_k | H_k) of each recorded action, in (0, 1].
        n_remaining: ``(...)`` number of unevaluated candidates at that step.

    Returns:
        ``(...)`` float32 weights.
    """
    if not torch.all((behaviour_prob > 0) & (behaviour_prob <= 1)):
        bad = behaviour_prob[~((behaviour_prob > 0) & (behaviour_prob <= 1))]
        raise InputError(f"Behaviour probabilities must lie in (0, 1]; got {bad[:5].tolist()}")
    return (1.0 / (n_remaining.float() * behaviour_prob.float())).float()
