"""The ICEE transformer: a history encoder and a light candidate path.

The model reads the evaluated history ``(x_j, y_j)`` and scores every candidate in one
forward pass per decision:

1. ``embed_candidates``: an MLP of each candidate's own coordinates. It does not depend
   on the history, so a campaign computes it once.
2. ``encode_history``: self-attention over the history tokens plus one learned "null"
   token. Attention logits carry a kernel-like bias ``-s_h ||x_i - x_j||^2 / d`` with a
   learned scale ``s_h`` per head. No positions are used, so the encoding is a function
   of the history as a set (order-invariant).
3. ``score``: candidates cross-attend to the encoded history (never to each other), with
   the same kind of distance bias, then an MLP. A candidate's score therefore does not
   depend on which other candidates are present, and the cost is linear in N.

The head gives two outputs per candidate. The first is the ``c = 1`` logit; ``log_policy``
turns it into ``log p(a | c=1, H)`` up to a constant, according to how the model was
trained (see :mod:`icee_bo.training`). The second is the ``c = 0`` logit of the sparse
objective or, for a dense model with ``ei_head=True``, the expected improvement
(``softplus`` of it, in units of :func:`value_scale`): the graded return-to-go
``max(0, y* - y(a))`` regressed on every candidate, whose conditional mean is EI.

History tokens carry order-invariant features only (standardised value, gap to the
incumbent, incumbent flag, log history size); the return-to-go of past evaluations is
a function of their order and carries no information about PI given the set, so it is
a training target here, not an input.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from icee_bo.distances import add_level_mismatch
from icee_bo.values import standardize, value_scale
from icee_bo.errors import ConfigError

__all__ = ["ModelConfig", "ICEEModel", "history_features", "standardize", "value_scale", "SCORE_RULES",
           "VALUE_FEATURES", "ACQUISITIONS"]

SCORE_RULES = ("logsigmoid", "logit")
VALUE_FEATURES = ("z", "z+rank", "rank")
ACQUISITIONS = ("pi", "ei")
EI_OUTPUTS = ("softplus", "log")  # what the model's scores rank by: probability or expected improvement
# "z": z, z - z_min, is_best, log(1 + t); "z+rank": also the normal score of the rank;
# "rank": the same four with the normal score of the rank in place of z (a function of the ranks only)
N_HIST_FEATURES = {"z": 4, "z+rank": 5, "rank": 4}


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`ICEEModel`.

    Attributes:
        d_max: largest input dimension; inputs are zero-padded to it.
        width: model width.
        heads: attention heads.
        history_layers: self-attention layers over the history.
        candidate_layers: cross-attention layers of the candidate path.
        mlp_ratio: hidden width of each MLP, in multiples of ``width``.
        score_rule: how the ``c=1`` logit maps to ``log p(a | c=1, H)``: ``"logsigmoid"``
            for the dense objective (the logit estimates PI), ``"logit"`` for the
            paper's softmax objective.
        value_features: ``"z"`` (standardised values, gap to the incumbent, incumbent flag,
            history size) or ``"z+rank"`` (also the normal score of each value's rank,
            which a monotone transform of ``y`` leaves unchanged) or ``"rank"`` (the four
            features computed from the normal scores of the ranks instead of ``z``: a function of
            the ranks only, so decisions are invariant to every increasing transform of ``y``,
            as in Gaussian-copula BO).
        categorical: the model reads a per-dimension categorical flag; along a flagged
            dimension the distance bias counts a mismatch of levels (0 or 1, as a continuous
            dimension's largest squared distance) instead of the squared coordinate difference,
            and the coordinate itself (an arbitrary code) is not an input, so decisions do not
            depend on how the levels are numbered.
        screen: the model has a first-stage scorer (:class:`Screen`): a narrow
            distance-attention reader of the encoded history that scores a candidate in a few
            thousand multiply-adds, trained on the same targets, for cascades over large sets.
        screen_heads: attention heads of the first stage.
        screen_keys: the first stage reads the null token and the ``screen_keys`` best-valued
            history points only (0: every point), which bounds its cost for long histories.
        ei_head: the second output estimates expected improvement (dense objective only).
        ei_output: how that output maps to EI: ``"softplus"`` (``EI = softplus(o)``, trained by
            squared error on the improvement) or ``"log"`` (``EI = exp(o)``: ``o`` is log EI,
            trained by squared log error on exact-posterior EI where known, which keeps the
            ranking of the small EIs of late histories accurate).
        acquisition: the rule the optimiser uses by default, one of :data:`ACQUISITIONS`
            (``"ei"`` needs ``ei_head``).
    """

    d_max: int = 8
    width: int = 64
    heads: int = 4
    history_layers: int = 3
    candidate_layers: int = 2
    mlp_ratio: int = 2
    score_rule: str = "logsigmoid"
    value_features: str = "z"
    ei_head: bool = False
    ei_output: str = "softplus"
    acquisition: str = "pi"
    categorical: bool = False
    screen: bool = False
    screen_heads: int = 4
    screen_keys: int = 0

    def __post_init__(self) -> None:
        if self.width % self.heads:
            raise ConfigError(f"width must be divisible by heads, got {self.width=}, {self.heads=}")
        if self.score_rule not in SCORE_RULES:
            raise ConfigError(f"score_rule must be one of {SCORE_RULES}, got {self.score_rule!r}")
        if self.screen_keys < 0:
            raise ConfigError(f"screen_keys must be >= 0, got {self.screen_keys}")
        for name in ("d_max", "width", "heads", "history_layers", "candidate_layers", "mlp_ratio", "screen_heads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.value_features not in VALUE_FEATURES:
            raise ConfigError(f"value_features must be one of {VALUE_FEATURES}, got {self.value_features!r}")
        if self.ei_output not in EI_OUTPUTS:
            raise ValueError(f"ei_output must be one of {EI_OUTPUTS}, got {self.ei_output!r}")
        if self.ei_head and self.score_rule != "logsigmoid":
            raise ConfigError("ei_head needs the dense objective's score_rule='logsigmoid'")
        if self.acquisition not in self.acquisitions:
            raise ConfigError(f"acquisition must be one of {self.acquisitions} for this model, got {self.acquisition!r}")

    @property
    def acquisitions(self) -> tuple[str, ...]:
        """The rules this model can rank candidates by."""
        return ACQUISITIONS if self.ei_head else ("pi",)


def history_features(y: torch.Tensor, valid: torch.Tensor, kind: str = "z") -> torch.Tensor:
    """Order-invariant value features of each history token.

    ``y`` is standardised by :func:`standardize` (float64), so features (and hence decisions)
    do not change under ``y -> a y + b`` with ``a > 0``. With ``kind="z+rank"`` a fifth
    feature, the normal score ``Φ^{-1}((rank - 1/2) / t)`` of each value, is unchanged by
    any increasing transform of ``y``. Ranks and the best flag are taken from the raw values
    in float64, before any scaling: an outlier (a 1e300 penalty) shrinks the other values'
    z-scores to one float but does not merge their ranks or flag them all best.

    Args:
        y: ``(S, T)`` values, lower is better; entries where ``valid`` is False are ignored.
        valid: ``(S, T)`` bool mask of the history entries of each row (at least one).
        kind: one of :data:`VALUE_FEATURES`.

    Returns:
        ``(S, T, 4 or 5)`` float32 features: z, z - min z, 1[y == min y], log(1 + t)[, rank score]
        (``"rank"``: the normal score in place of z in the first three).
    """
    z64 = standardize(y, valid)[0]
    key = torch.where(valid, y.to(torch.float64), math.inf)  # raw values: ranks and the best flag
    v = valid.float()
    n = v.sum(1, keepdim=True).clamp_min(1.0)
    zmin = torch.where(valid, z64, math.inf).min(1, keepdim=True).values
    gap = (z64 - zmin).float()
    is_best = (key <= key.min(1, keepdim=True).values).float()
    z = z64.float()
    logt = torch.log1p(n).expand_as(z) / math.log(101.0)
    if kind == "z":
        return torch.stack([z, gap, is_best, logt], dim=-1) * v.unsqueeze(-1)
    # rank with ties averaged: count of smaller plus half the equal ones (O(T^2), T <= a few hundred)
    less = (key.unsqueeze(2) > key.unsqueeze(1)).to(torch.float64)  # (S, T, T): key_j < key_i
    equal = (key.unsqueeze(2) == key.unsqueeze(1)).to(torch.float64)
    rank = (less * valid.unsqueeze(1)).sum(2) + 0.5 * (equal * valid.unsqueeze(1)).sum(2)  # in (0, t)
    p = (rank / n.to(torch.float64)).clamp(1e-6, 1 - 1e-6)
    score = math.sqrt(2.0) * torch.erfinv(2 * p - 1)  # (S, T) float64 normal scores
    if kind == "z+rank":
        feats = [z, gap, is_best, logt, score.float()]
    else:  # "rank": every value feature from the normal scores, none from the values themselves
        smin = torch.where(valid, score, math.inf).min(1, keepdim=True).values
        sgap = score - smin
        feats = [score.float(), sgap.float(), (sgap <= 0).float(), logt]
    return torch.stack(feats, dim=-1) * v.unsqueeze(-1)


class MLP(nn.Module):
    def __init__(self, width: int, hidden: int):
        super().__init__()
        self.fc = nn.Linear(width, hidden)
        self.proj = nn.Linear(hidden, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(F.relu(self.fc(x)))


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

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(width, 2 * width)
        self.o = nn.Linear(width, width)
        # scales s_h log-spaced over kernel widths the prior covers, s = softplus(raw)
        init = torch.logspace(math.log10(2.0), math.log10(200.0), heads)
        self.raw_scale = nn.Parameter(init + torch.log(-torch.expm1(-init)))  # softplus^-1, overflow-safe

    def forward(self, xq: torch.Tensor, xkv: torch.Tensor, uq: torch.Tensor, uk: torch.Tensor,
                key_mask: torch.Tensor | None, mismatch: torch.Tensor | None = None) -> torch.Tensor:
        """Args:
            xq: ``(S, Q, w)`` queries; xkv: ``(S, K, w)`` keys/values, null token first;
            uq: ``(S, Q, D)`` query positions / sqrt(d); uk: ``(S, K-1, D)`` key positions / sqrt(d);
            key_mask: ``(S, 1, 1, K)`` additive mask (0 valid, -inf padding) or None;
            mismatch: ``(S, 1, Q, K-1)`` categorical mismatches / d (the categorical part of the
            squared distance), or None when no dimension is categorical.

        Returns:
            ``(S, Q, w)``.
        """
        S, Q, w = xq.shape
        K = xkv.shape[1]
        h, dh = self.heads, w // self.heads
        s = F.softplus(self.raw_scale).view(1, h, 1, 1)
        q = self.q(xq).view(S, Q, h, dh).transpose(1, 2) * dh**-0.5  # (S, h, Q, dh)
        # a key bias adds q.b_k to every logit of a query alike (the null key included), so it
        # cannot change the softmax; it is left out, which keeps its gradient exactly zero
        b = self.kv.bias
        kv_bias = torch.cat([torch.zeros_like(b[:w]), b[w:]])
        k, v = F.linear(xkv, self.kv.weight, kv_bias).view(S, K, 2, h, dh).permute(2, 0, 3, 1, 4)  # each (S, h, K, dh)
        uq2 = uq.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, Q, 1)
        q_aug = torch.cat([q, (2 * s) * uq.unsqueeze(1), torch.ones_like(uq2).expand(S, h, Q, 1), s * uq2], -1)
        uk2 = uk.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, K-1, 1)
        k_pos = torch.cat([uk.unsqueeze(1).expand(S, h, K - 1, -1), -s * uk2, torch.zeros_like(uk2).expand(S, h, K - 1, 1)], -1)
        k_null = torch.zeros(S, h, 1, k_pos.shape[-1], dtype=k.dtype, device=k.device)
        k_null[..., -1] = 1.0
        k_aug = torch.cat([k, torch.cat([k_null, k_pos], dim=2)], -1)  # (S, h, K, dh + D + 2)
        logits = q_aug @ k_aug.transpose(-1, -2)  # (S, h, Q, K)
        if mismatch is not None:  # the null key has no position: no mismatch
            logits = logits - s * F.pad(mismatch, (1, 0))
        if key_mask is not None:
            logits = logits + key_mask
        out = torch.softmax(logits, dim=-1) @ v  # (S, h, Q, dh)
        return self.o(out.transpose(1, 2).reshape(S, Q, w))


class Block(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.ln_q = nn.LayerNorm(cfg.width)
        self.attn = DistanceAttention(cfg.width, cfg.heads)
        self.ln_m = nn.LayerNorm(cfg.width)
        self.mlp = MLP(cfg.width, cfg.mlp_ratio * cfg.width)

    def forward(self, x, mem, uq, uk, key_mask, mismatch=None):
        xn = self.ln_q(x)
        x = x + self.attn(xn, xn if mem is None else mem, uq, uk, key_mask, mismatch)
        return x + self.mlp(self.ln_m(x))


def _positions(x: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None) -> torch.Tensor:
    """Positions for the distance bias: continuous coordinates divided by sqrt(d), so that
    squared distances are per-dimension averages; categorical dimensions (``cat``) are zeroed
    (their part of the distance is :func:`_mismatch`). Columns beyond the largest active ``d``
    are zero in every row, so they are dropped (an exact saving).

    Args:
        x: ``(S, M, D)``; d: ``(S,)``; cat: ``(S, D)`` bool or None.

    Returns:
        ``(S, M, max(d))``.
    """
    u = x if cat is None else x.masked_fill(cat.unsqueeze(1), 0.0)
    return u[..., : int(d.max())] * d.float().rsqrt().view(-1, 1, 1)


def _mismatch(xq: torch.Tensor, xk: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None) -> torch.Tensor | None:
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


class Screen(nn.Module):
    """First-stage scorer for cascades: distance attention with no query content.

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
        # DistanceAttention): query [2s u, 1, s|u|^2], key [u_j, b_j - s|u_j|^2, 0], null key [0, b_0, 1]
        uh2 = uh.square().sum(-1, keepdim=True).unsqueeze(1)  # (S, 1, K-1, 1)
        k_pos = torch.cat([uh.unsqueeze(1).expand(S, h, K - 1, -1), bias[:, :, 1:] - s * uh2,
                           torch.zeros_like(uh2).expand(S, h, K - 1, 1)], -1)
        k_null = torch.cat([torch.zeros(S, h, 1, uh.shape[-1], dtype=uh.dtype, device=uh.device), bias[:, :, :1],
                            torch.ones(S, h, 1, 1, dtype=uh.dtype, device=uh.device)], -1)
        logits = q_aug @ torch.cat([k_null, k_pos], 2).transpose(-1, -2)  # (S, h, Q, K)
        if mismatch is not None:
            logits = logits - s * F.pad(mismatch, (1, 0))
        if key_mask is not None:
            logits = logits + key_mask
        out = (torch.softmax(logits, dim=-1) @ v).transpose(1, 2).reshape(S, Q, h * dv)  # (S, Q, h dv)
        lin = self.mlp[0]
        hidden = F.relu(F.linear(out, lin.weight[:, : h * dv]) + c1)
        return self.mlp[2](hidden)


class Outputs(NamedTuple):
    """:meth:`ICEEModel.forward`'s outputs, each ``(S, Q, 2)`` or None where not computed."""

    full: torch.Tensor | None
    first_stage: torch.Tensor | None


class ICEEModel(nn.Module):
    """ICEE policy network. See the module docstring for the architecture.

    Every method takes ``cat``, an ``(S, d_max)`` bool flag of categorical dimensions (None: none),
    used by models with ``cfg.categorical``.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        w, D = cfg.width, cfg.d_max
        n_in = (3 if cfg.categorical else 2) * D  # coordinates, active-dimension mask[, categorical flag]
        self.cand_embed = nn.Sequential(nn.Linear(n_in, w), nn.ReLU(), nn.Linear(w, w))
        self.hist_embed = nn.Sequential(nn.Linear(n_in + N_HIST_FEATURES[cfg.value_features], w), nn.ReLU(), nn.Linear(w, w))
        self.null = nn.Parameter(torch.zeros(1, 1, w))
        self.hist_blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.history_layers))
        self.ln_mem = nn.LayerNorm(w)
        self.cand_blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.candidate_layers))
        self.ln_out = nn.LayerNorm(w)
        self.head = nn.Linear(w, 2)
        self.screen = Screen(w, heads=cfg.screen_heads) if cfg.screen else None

    def forward(self, batch, full: bool = True, first_stage: bool | None = None, frozen: bool = False) -> "Outputs":
        """Outputs of the candidates ``batch.xq`` given the history ``batch.xh``, ``batch.yh``, ``batch.valid``.

        The one pass the training loss takes; :class:`icee_bo.decision.CandidateScorer` runs the same
        steps (:meth:`encode_history`, :meth:`embed_candidates`, :meth:`score`, :meth:`screen_features`,
        :meth:`score_screen`) with the candidate part computed once per campaign and in chunks.

        Args:
            batch: anything with ``xh`` ``(S, T, d_max)``, ``yh`` ``(S, T)``, ``valid`` ``(S, T)``,
                ``xq`` ``(S, Q, d_max)``, ``d`` ``(S,)`` and ``cat`` (``(S, d_max)`` bool or None),
                e.g. an :class:`icee_bo.data.Batch`.
            full: compute the full model's outputs.
            first_stage: compute the first stage's outputs, from a detached history encoding and
                candidate embedding (so the full model's gradient is unchanged by them); None: when
                the model has a first stage.
            frozen: the history encoding, candidate embedding and full outputs carry no graph (only
                the first stage trains).

        Returns:
            :class:`Outputs`: ``full`` and ``first_stage``, each ``(S, Q, 2)`` (read by
            :meth:`log_policy`) or None where not computed.
        """
        b = batch
        with torch.no_grad() if frozen else contextlib.nullcontext():
            memory, key_mask = self.encode_history(b.xh, b.yh, b.valid, b.d, b.cat)
            q = self.embed_candidates(b.xq, b.d, b.cat)
            logits = self.score(q, b.xq, memory, key_mask, b.xh, b.d, b.cat) if full else None
        first = None
        if first_stage or (first_stage is None and self.screen is not None):
            cache = self.screen_features(q.detach(), b.xq, b.d, b.cat)
            first = self.score_screen(cache, b.xq, memory.detach(), key_mask, b.xh, b.d, b.cat, b.yh, b.valid)
        return Outputs(logits, first)

    def _inputs(self, x: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None) -> torch.Tensor:
        # (S, n, D) coordinates -> (S, n, 2D or 3D) with the active-dimension mask [and categorical flags]
        S, n, D = x.shape
        m = (torch.arange(D, device=d.device).unsqueeze(0) < d.unsqueeze(1)).to(x.dtype)  # (S, D)
        parts = [x, m.unsqueeze(1).expand(S, n, D)]
        if self.cfg.categorical:
            flag = torch.zeros(S, D, dtype=x.dtype, device=x.device) if cat is None else cat.to(x.dtype)
            # a categorical code is an arbitrary label: the model sees only the flag (and, through the
            # distance bias, which levels match), so relabelling the levels changes no decision
            parts[0] = x * (1 - flag).unsqueeze(1)
            parts.append(flag.unsqueeze(1).expand(S, n, D))
        elif cat is not None and bool(cat.any()):
            raise ConfigError("This model has no categorical inputs (cfg.categorical is False)")
        return torch.cat(parts, dim=-1)

    def embed_candidates(self, x: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None = None) -> torch.Tensor:
        """History-independent candidate states.

        Args:
            x: ``(S, N, d_max)`` candidates in the unit cube, zero-padded.
            d: ``(S,)`` active dimensions.

        Returns:
            ``(S, N, width)``.
        """
        return self.cand_embed(self._inputs(x, d, cat))

    def encode_history(self, xh: torch.Tensor, yh: torch.Tensor, valid: torch.Tensor, d: torch.Tensor,
                       cat: torch.Tensor | None = None):
        """Encode the history as a set.

        Args:
            xh: ``(S, T, d_max)`` evaluated points; yh: ``(S, T)`` their values;
            valid: ``(S, T)`` bool mask of real (non-padding) entries; d: ``(S,)``.

        Returns:
            memory ``(S, T+1, width)`` (null token first) and the additive key mask
            ``(S, 1, 1, T+1)``, or None when every entry is valid.
        """
        S, T, _ = xh.shape
        tok = self.hist_embed(torch.cat([self._inputs(xh, d, cat), history_features(yh, valid, self.cfg.value_features)], dim=-1))
        tok = torch.cat([self.null.expand(S, 1, -1), tok], dim=1)  # (S, T+1, w)
        key_mask = None
        if not bool(valid.all()):
            key_mask = F.pad(torch.where(valid, 0.0, -math.inf), (1, 0)).view(S, 1, 1, T + 1)
        uh = _positions(xh, d, cat)
        uq = F.pad(uh, (0, 0, 1, 0))  # the null token, as a query, has no position: it sits at the origin
        mm = _mismatch(xh, xh, d, cat)
        if mm is not None:
            mm = F.pad(mm, (0, 0, 1, 0))  # (S, 1, T+1, T): the null query has no mismatch either
        for blk in self.hist_blocks:
            tok = blk(tok, None, uq, uh, key_mask, mm)
        return self.ln_mem(tok), key_mask

    def score(self, q: torch.Tensor, xc: torch.Tensor, memory: torch.Tensor, key_mask: torch.Tensor | None,
              xh: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None = None) -> torch.Tensor:
        """Logits of every candidate given the encoded history.

        Args:
            q: ``(S, Q, width)`` from :meth:`embed_candidates`; xc: ``(S, Q, d_max)``;
            memory, key_mask: from :meth:`encode_history`; xh: ``(S, T, d_max)``; d: ``(S,)``.

        Returns:
            ``(S, Q, 2)`` logits for ``c = 1`` and ``c = 0``.
        """
        uc, uh = _positions(xc, d, cat), _positions(xh, d, cat)
        mm = _mismatch(xc, xh, d, cat)
        for blk in self.cand_blocks:
            q = blk(q, memory, uc, uh, key_mask, mm)
        return self.head(self.ln_out(q))

    def screen_features(self, q: torch.Tensor, xc: torch.Tensor, d: torch.Tensor,
                        cat: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The first stage's history-independent inputs (computed once per campaign).

        Args:
            q: ``(S, N, width)`` from :meth:`embed_candidates`; xc: ``(S, N, d_max)``; d: ``(S,)``.

        Returns:
            :meth:`Screen.candidate_cache` of the candidates: ``(S, h, N, max(d) + 2)`` and ``(S, N, hidden)``.
        """
        if self.screen is None:
            raise ConfigError("This model has no first-stage scorer (cfg.screen is False)")
        return self.screen.candidate_cache(self.screen.cand(q), _positions(xc, d, cat))

    def score_screen(self, cache: tuple[torch.Tensor, torch.Tensor], xc: torch.Tensor, memory: torch.Tensor,
                     key_mask: torch.Tensor | None, xh: torch.Tensor, d: torch.Tensor,
                     cat: torch.Tensor | None = None, yh: torch.Tensor | None = None,
                     valid: torch.Tensor | None = None) -> torch.Tensor:
        """First-stage outputs ``(S, Q, 2)`` (read by :meth:`log_policy` like :meth:`score`'s), from
        :meth:`screen_features` ``cache`` of the candidates ``xc`` and the same history encoding.
        With ``cfg.screen_keys = m > 0`` the values ``yh`` ``(S, T)`` (and ``valid``) are needed: only
        the null token and the m best valid history points are read."""
        if self.screen is None:
            raise ConfigError("This model has no first-stage scorer (cfg.screen is False)")
        m = self.cfg.screen_keys
        if m and xh.shape[1] > m:
            if yh is None:
                raise ConfigError("screen_keys > 0 needs the history values yh")
            key = yh if valid is None else torch.where(valid, yh, math.inf)
            keep = torch.topk(key, m, dim=1, largest=False).indices  # (S, m): the m best points
            xh = torch.gather(xh, 1, keep.unsqueeze(-1).expand(-1, -1, xh.shape[-1]))
            tok = torch.cat([torch.zeros_like(keep[:, :1]), keep + 1], 1)  # the null token and the kept ones
            memory = torch.gather(memory, 1, tok.unsqueeze(-1).expand(-1, -1, memory.shape[-1]))
            if key_mask is not None:
                key_mask = torch.gather(key_mask, 3, tok.view(tok.shape[0], 1, 1, -1))
        return self.screen(*cache, memory, _positions(xh, d, cat), key_mask, _mismatch(xc, xh, d, cat))

    def log_policy(self, logits: torch.Tensor, acquisition: str = "pi") -> torch.Tensor:
        """Log-scores to rank (greedy) or sample (``p ∝ exp``) candidates, from :meth:`score`'s output.

        ``"pi"``: ``log p(a | c=1, H)`` up to an additive constant (the ICEE policy, ∝ PI).
        ``"ei"``: ``log EI(a | H)`` (units of :func:`value_scale`), from the EI head.

        Args:
            logits: ``(..., 2)``.
            acquisition: one of :attr:`ModelConfig.acquisitions`.

        Returns:
            ``(...)``.
        """
        if acquisition == "ei":
            if not self.cfg.ei_head:
                raise ConfigError(f"This model has no EI head; its acquisitions are {self.cfg.acquisitions}")
            if self.cfg.ei_output == "log":
                return logits[..., 1]
            return torch.log(self.expected_improvement(logits).clamp_min(1e-30))
        if acquisition != "pi":
            raise ConfigError(f"acquisition must be one of {self.cfg.acquisitions}, got {acquisition!r}")
        c1 = logits[..., 0]
        return F.logsigmoid(c1) if self.cfg.score_rule == "logsigmoid" else c1

    def expected_improvement(self, logits: torch.Tensor) -> torch.Tensor:
        """``(...)`` EI estimate (units of :func:`value_scale`) from ``(..., 2)`` outputs of an EI-head model."""
        o = logits[..., 1]
        return torch.exp(o.clamp(max=30.0)) if self.cfg.ei_output == "log" else F.softplus(o)
