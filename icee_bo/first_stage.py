"""The first stage: the cheap scorer of :class:`icee_bo.model.ICEEModel` that the cascade uses.

Terms used across the package: the *first stage* is this scorer (its switch is the model config
key ``screen``, its weights are ``screen.*``, and the class keeps the name :class:`Screen`, as saved
checkpoints do); the *cascade* is the two-stage decision of :class:`icee_bo.decision.CandidateScorer`:
the first stage ranks every candidate, and only the best ``shortlist`` of them get the full model's
score.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from icee_bo.attention import key_softmax

__all__ = ["Screen"]


class Screen(nn.Module):
    """The first stage: distance attention with no query content.

    Each encoded history token gives, per head, a logit bias ``b`` and a small value vector;
    a candidate attends with logits ``b_j - s_h ||u - u_j||^2`` (the null token: ``b_0``), and
    an MLP of the attended values and the candidate's own (cached) features gives the same two
    outputs as the full model. Per candidate this costs about ``K (D + 2 + dv) h`` multiply-adds
    for ``K`` history tokens, a few per cent of the full candidate path.
    """

    def __init__(self, width: int, heads: int = 4, dv: int = 4, hidden: int = 32):
        super().__init__()
        self.heads, self.dv = heads, dv
        self.key = nn.Linear(width, heads * (1 + dv))
        self.cand = nn.Linear(width, hidden)
        self.mlp = nn.Sequential(nn.Linear(heads * dv + hidden, hidden), nn.ReLU(), nn.Linear(hidden, 2))
        init = torch.logspace(math.log10(2.0), math.log10(200.0), heads)
        self.raw_scale = nn.Parameter(init + torch.log(-torch.expm1(-init)))

    def candidate_cache(self, c: torch.Tensor, uc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The history-independent inputs of :meth:`forward`, computed once per candidate set.

        Args:
            c: ``(S, Q, hidden)`` ``self.cand`` of the candidate embeddings; uc: ``(S, Q, D)`` positions.

        Returns:
            ``q_aug`` ``(S, h, Q, D + 2)`` (augmented queries, see :meth:`forward`) and ``c1``
            ``(S, Q, hidden)`` (the candidate's share of the MLP's first layer, bias included).
        """
        S, Q, _ = uc.shape
        s = F.softplus(self.raw_scale).view(1, self.heads, 1, 1)
        uc2 = uc.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, Q, 1)
        q_aug = torch.cat([(2 * s) * uc.unsqueeze(1), torch.ones_like(uc2).expand(S, self.heads, Q, 1), s * uc2], -1)
        lin = self.mlp[0]
        c1 = F.linear(c, lin.weight[:, self.heads * self.dv:], lin.bias)
        return q_aug, c1

    def forward(self, q_aug: torch.Tensor, c1: torch.Tensor, memory: torch.Tensor, uh: torch.Tensor,
                key_mask: torch.Tensor | None, mismatch: torch.Tensor | None) -> torch.Tensor:
        """Args:
            q_aug, c1: :meth:`candidate_cache` of the ``Q`` candidates; memory: ``(S, K, w)`` encoded
            history, null first; uh: ``(S, K-1, D)`` history positions; key_mask: ``(S, 1, 1, K)`` or
            None; mismatch: ``(S, 1, Q, K-1)`` or None.

        Returns:
            ``(S, Q, 2)`` outputs, read like :meth:`ICEEModel.score`'s.
        """
        S, h, Q, _ = q_aug.shape
        K = memory.shape[1]
        dv = self.dv
        s = F.softplus(self.raw_scale).view(1, h, 1, 1)
        kb = self.key(memory).view(S, K, h, 1 + dv).transpose(1, 2)  # (S, h, K, 1 + dv)
        bias, v = kb[..., :1], kb[..., 1:]  # (S, h, K, 1), (S, h, K, dv)
        # logits b_j - s|u - u_j|^2 less the common -s|u|^2, as one product of augmented vectors (see
        # icee_bo.attention.DistanceAttention): query [2s u, 1, s|u|^2], key [u_j, b_j - s|u_j|^2, 0], null key [0, b_0, 1]
        uh2 = uh.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, K-1, 1)
        k_pos = torch.cat([uh.unsqueeze(1).expand(S, h, K - 1, -1), bias[:, :, 1:] - s * uh2,
                           torch.zeros_like(uh2).expand(S, h, K - 1, 1)], -1)
        k_null = torch.cat([torch.zeros(S, h, 1, uh.shape[-1], dtype=uh.dtype, device=uh.device), bias[:, :, :1],
                            torch.ones(S, h, 1, 1, dtype=uh.dtype, device=uh.device)], -1)
        logits = q_aug @ torch.cat([k_null, k_pos], 2).transpose(-1, -2)  # (S, h, Q, K)
        if mismatch is not None:
            logits = logits - s * F.pad(mismatch, (1, 0))
        out = (key_softmax(logits, key_mask) @ v).transpose(1, 2).reshape(S, Q, h * dv)  # (S, Q, h dv)
        lin = self.mlp[0]
        hidden = F.relu(F.linear(out, lin.weight[:, : h * dv]) + c1)
        return self.mlp[2](hidden)
