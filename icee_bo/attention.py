"""The layers of :class:`icee_bo.model.ICEEModel`: attention whose logits carry a kernel-like
distance bias, and the positions and categorical mismatches that bias is computed from."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from icee_bo.distances import add_level_mismatch
from icee_bo.errors import ConfigError

__all__ = ["MLP", "DistanceAttention", "Block", "positions", "mismatch", "key_softmax", "floor_logits", "WEIGHT_FLOOR"]

# the first stage's attention weights below e^-60 of a query's largest are raised to that: over 10^5 and more
# candidates, far keys' weights would otherwise underflow into denormal floats, which x86 computes many times
# slower (issue 20; the cascade 1.26x faster at N = 100,000, benchmarks/results/speed/weight-floor.md)
WEIGHT_FLOOR = 60.0


def floor_logits(logits: torch.Tensor, key_mask: torch.Tensor | None = None) -> torch.Tensor:
    """``logits`` ``(..., K)`` with the key mask added (additive ``0`` / ``-inf``, broadcastable, or None) and every
    unmasked logit at most :data:`WEIGHT_FLOOR` below its row's largest; masked keys stay at -inf."""
    if key_mask is not None:
        logits = logits + key_mask
    floor = logits.detach().amax(-1, keepdim=True) - WEIGHT_FLOOR
    logits = torch.clamp(logits, min=floor)
    if key_mask is not None:
        logits = logits + key_mask  # the clamp raised masked keys to the floor: back to -inf
    return logits


def key_softmax(logits: torch.Tensor, key_mask: torch.Tensor | None = None) -> torch.Tensor:
    """Softmax over the last (key) dimension of :func:`floor_logits`: no weight underflows below e^-60 of its
    row's largest, and masked keys get exactly 0."""
    return torch.softmax(floor_logits(logits, key_mask), dim=-1)


class MLP(nn.Module):
    """Two layers with a ReLU between."""

    def __init__(self, width: int, hidden: int):
        super().__init__()
        self.fc = nn.Linear(width, hidden)
        self.proj = nn.Linear(hidden, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(F.relu(self.fc(x), inplace=True))  # in place: the hidden layer is a fresh tensor


class DistanceAttention(nn.Module):
    """Multi-head attention whose logits are biased by ``-s_h * ||x_q - x_k||^2 / d``.

    The bias is folded into the dot product instead of materialising an
    ``(S, h, Q, K)`` bias tensor: with ``u = x / sqrt(d)``,
    ``-s||u_q - u_k||^2 = 2s u_q.u_k - s|u_k|^2 - s|u_q|^2``, and the last term is the
    same for every key of a query, so it cancels in the softmax, except against the
    null key (which has no position and bias 0): the null key gets ``+s|u_q|^2``.
    Queries and keys are augmented with ``[2s u_q, 1, s|u_q|^2]`` and
    ``[u_k, -s|u_k|^2, 0]`` (null key: ``[0, 0, 1]``), which gives exactly the bias above.
    """

    def __init__(self, width: int, heads: int, kv_width: int | None = None):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(kv_width or width, 2 * width)  # keys and values of width ``width`` from inputs of ``kv_width``
        self.o = nn.Linear(width, width)
        # scales s_h log-spaced over kernel widths the prior covers, s = softplus(raw)
        init = torch.logspace(math.log10(2.0), math.log10(200.0), heads)
        self.raw_scale = nn.Parameter(init + torch.log(-torch.expm1(-init)))  # softplus^-1, overflow-safe

    def scales(self) -> torch.Tensor:
        """``(1, h, 1, 1)`` the heads' distance scales ``s_h``."""
        return F.softplus(self.raw_scale).view(1, self.heads, 1, 1)

    def query_positions(self, uq: torch.Tensor) -> torch.Tensor:
        """The position part ``[2s u_q, 1, s|u_q|^2]`` of the augmented queries: ``(S, h, Q, D + 2)`` from
        ``uq`` ``(S, Q, D)``. It does not depend on the history, so a campaign can compute it once
        (:meth:`icee_bo.model.ICEEModel.candidate_queries`)."""
        S, Q, _ = uq.shape
        s = self.scales()
        uq2 = uq.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, Q, 1)
        return torch.cat([(2 * s) * uq.unsqueeze(1), torch.ones_like(uq2).expand(S, self.heads, Q, 1), s * uq2], -1)

    def queries(self, xq: torch.Tensor, q_pos: torch.Tensor) -> torch.Tensor:
        """Augmented queries ``(S, h, Q, dh + D + 2)`` of the (normed) query states ``xq`` ``(S, Q, w)``, with
        ``q_pos`` from :meth:`query_positions`."""
        S, Q, w = xq.shape
        h, dh = self.heads, w // self.heads
        q = self.q(xq).view(S, Q, h, dh).transpose(1, 2) * dh**-0.5  # (S, h, Q, dh)
        return torch.cat([q, q_pos], -1)

    def forward(self, xq: torch.Tensor, xkv: torch.Tensor, uq: torch.Tensor, uk: torch.Tensor,
                key_mask: torch.Tensor | None, mismatch: torch.Tensor | None = None,
                q_aug: torch.Tensor | None = None) -> torch.Tensor:
        """Args:
            xq: ``(S, Q, w)`` queries (unused when ``q_aug`` is given); xkv: ``(S, K, kv_width)`` keys/values, null
            token first;
            uq: ``(S, Q, D)`` query positions / sqrt(d) (unused when ``q_aug`` is given); uk: ``(S, K-1, D)``
            key positions / sqrt(d);
            key_mask: ``(S, 1, 1, K)`` additive mask (0 valid, -inf padding) or None;
            mismatch: ``(S, 1, Q, K-1)`` categorical mismatches / d (the categorical part of the
            squared distance), or None when no dimension is categorical;
            q_aug: ``(S, h, Q, dh + D + 2)`` the augmented queries (:meth:`queries`) when already
            computed, else None.

        Returns:
            ``(S, Q, w)``.
        """
        if q_aug is None:
            q_aug = self.queries(xq, self.query_positions(uq))
        S, h, Q, _ = q_aug.shape
        K = xkv.shape[1]
        w = self.o.in_features
        dh = w // h
        s = self.scales()
        # a key bias adds q.b_k to every logit of a query alike (the null key included), so it
        # cannot change the softmax; it is left out, which keeps its gradient exactly zero
        b = self.kv.bias
        kv_bias = torch.cat([torch.zeros_like(b[:w]), b[w:]])
        k, v = F.linear(xkv, self.kv.weight, kv_bias).view(S, K, 2, h, dh).permute(2, 0, 3, 1, 4)  # each (S, h, K, dh)
        uk2 = uk.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, K-1, 1)
        k_pos = torch.cat([uk.unsqueeze(1).expand(S, h, K - 1, -1), -s * uk2, torch.zeros_like(uk2).expand(S, h, K - 1, 1)], -1)
        k_null = torch.zeros(S, h, 1, k_pos.shape[-1], dtype=k.dtype, device=k.device)
        k_null[..., -1] = 1.0
        k_aug = torch.cat([k, torch.cat([k_null, k_pos], dim=2)], -1)  # (S, h, K, dh + D + 2)
        # the distance bias, softmax and weighted sum stay in fp32 under a bf16 autocast (only the linear
        # layers take bf16): in bf16 a bias of s|u|^2 ~ 100 would carry errors of about one nat
        with torch.autocast(k.device.type, enabled=False):
            logits = q_aug.float() @ k_aug.float().transpose(-1, -2)  # (S, h, Q, K)
            if mismatch is not None:  # the null key has no position: no mismatch
                logits = logits - s * F.pad(mismatch, (1, 0))
            if key_mask is not None:
                logits = logits + key_mask
            # a plain softmax: along real campaigns at N = 1,024 these weights rarely reach denormals, and the
            # floor of key_softmax cost 2-9% there (benchmarks/results/speed/weight-floor.md)
            out = torch.softmax(logits, dim=-1) @ v.float()  # (S, h, Q, dh)
        return self.o(out.transpose(1, 2).reshape(S, Q, w))


class Block(nn.Module):
    """Pre-norm distance attention (self-attention with ``mem=None``, else cross-attention to a memory of
    ``memory_width``, default ``width``) and an MLP."""

    def __init__(self, width: int, heads: int, hidden: int, memory_width: int | None = None):
        super().__init__()
        self.ln_q = nn.LayerNorm(width)
        self.attn = DistanceAttention(width, heads, memory_width)
        self.ln_m = nn.LayerNorm(width)
        self.mlp = MLP(width, hidden)

    def forward(self, x, mem, uq, uk, key_mask, mismatch=None, q_aug=None):
        """``q_aug``: the attention's augmented queries of ``ln_q(x)`` when already computed
        (:meth:`DistanceAttention.queries`; cross-attention only), else None."""
        if q_aug is not None:
            if mem is None:
                raise ConfigError("precomputed queries (q_aug) are for cross-attention to a memory; got mem=None")
            return self._finish(x, self.attn(None, mem, None, uk, key_mask, mismatch, q_aug))
        xn = self.ln_q(x)
        return self._finish(x, self.attn(xn, xn if mem is None else mem, uq, uk, key_mask, mismatch))

    def _finish(self, x, attended):
        x = x + attended
        return x + self.mlp(self.ln_m(x))


def positions(x: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None,
              scale: torch.Tensor | None = None) -> torch.Tensor:
    """Positions for the distance bias: continuous coordinates divided by sqrt(d), so that
    squared distances are per-dimension averages; categorical dimensions (``cat``) are zeroed
    (their part of the distance is :func:`mismatch`). Columns beyond the largest active ``d``
    are zero in every row, so they are dropped (an exact saving).

    Args:
        x: ``(S, M, D)``; d: ``(S,)``; cat: ``(S, D)`` bool or None;
        scale: ``(S, D)`` per-dimension factors of the positions (a squared distance then weighs
            dimension ``j`` by ``scale_j^2``), or None (all 1).

    Returns:
        ``(S, M, max(d))``.
    """
    u = x if cat is None else x.masked_fill(cat.unsqueeze(1), 0.0)
    m = int(d.max())
    u = u[..., :m] * d.float().rsqrt().view(-1, 1, 1)
    return u if scale is None else u * scale[:, None, :m]


def mismatch(xq: torch.Tensor, xk: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None) -> torch.Tensor | None:
    """Categorical part of the squared distance: the number of categorical dimensions whose
    levels differ, divided by d.

    Args:
        xq: ``(S, Q, D)``; xk: ``(S, K, D)``; d: ``(S,)``; cat: ``(S, D)`` bool or None.

    Returns:
        ``(S, 1, Q, K)`` float32, or None when no dimension of any row is categorical.
    """
    if cat is None or not bool(cat.any()):
        return None
    out = torch.zeros(xq.shape[0], xq.shape[1], xk.shape[1], device=xq.device)
    return add_level_mismatch(out, xq, xk, cat.float() / d.float().unsqueeze(1)).unsqueeze(1)
