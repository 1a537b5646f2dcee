"""The ICEE transformer: a history encoder and a light candidate path.

The model reads the evaluated history ``(x_j, y_j)`` and scores every candidate in one
forward pass per decision:

1. ``embed_candidates``: an MLP of each candidate's own coordinates, and ``candidate_queries``
   (what the candidate blocks' attention queries need of them). Neither depends on the
   history, so a campaign computes them once.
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

History tokens carry order-invariant features only (:mod:`icee_bo.value_features`); the
return-to-go of past evaluations is a function of their order and carries no information about
PI given the set, so it is a training target here, not an input. The layers are in
:mod:`icee_bo.attention`.

A model with ``cfg.screen`` also has a *first stage* (:mod:`icee_bo.first_stage`), a cheap scorer that
the *cascade* (:class:`icee_bo.decision.CandidateScorer` with a ``shortlist``) runs on every candidate
before the full model scores the best few. :meth:`ICEEModel.forward` is the pass the training loss
takes; the scorer runs the same steps with the candidates' part cached.
"""

from __future__ import annotations

import contextlib
import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from icee_bo import bar_distribution as bars
from icee_bo.attention import Block, mismatch, positions
from icee_bo.errors import ConfigError
from icee_bo.first_stage import Screen
from icee_bo.model_config import ACQUISITIONS, PREDICTIVE_ACQUISITIONS, RANK_ONLY, SCORE_RULES, ModelConfig
from icee_bo.relevance import StatisticsRelevance, bounded_scales
from icee_bo.value_features import N_HIST_FEATURES, VALUE_FEATURES, history_features
from icee_bo.values import standardize, value_scale

__all__ = ["ModelConfig", "ICEEModel", "history_features", "standardize", "value_scale", "SCORE_RULES",
           "VALUE_FEATURES", "ACQUISITIONS", "PREDICTIVE_ACQUISITIONS", "RANK_ONLY"]


class Outputs(NamedTuple):
    """:meth:`ICEEModel.forward`'s outputs or None where not computed: ``full`` ``(S, Q, 2 + K)``
    (``K = cfg.predictive_bars``: the bar logits follow the two policy outputs), ``first_stage``
    ``(S, Q, 2)``."""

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
        w, wc, D = cfg.width, cfg.cand_width, cfg.d_max
        n_in = (3 if cfg.categorical else 2) * D  # coordinates, active-dimension mask[, categorical flag]
        self.cand_embed = nn.Sequential(nn.Linear(n_in, wc), nn.ReLU(), nn.Linear(wc, wc))
        self.hist_embed = nn.Sequential(nn.Linear(n_in + N_HIST_FEATURES[cfg.value_features], w), nn.ReLU(), nn.Linear(w, w))
        self.null = nn.Parameter(torch.zeros(1, 1, w))
        self.hist_blocks = nn.ModuleList(Block(w, cfg.heads, cfg.mlp_ratio * w) for _ in range(cfg.history_layers))
        self.ln_mem = nn.LayerNorm(w)
        self.cand_blocks = nn.ModuleList(Block(wc, cfg.heads, cfg.mlp_ratio * wc, memory_width=w)
                                         for _ in range(cfg.candidate_layers))
        self.ln_out = nn.LayerNorm(wc)
        self.head = nn.Linear(wc, 2)
        self.bar_head = nn.Linear(wc, cfg.predictive_bars) if cfg.predictive_bars else None
        if self.bar_head is not None:
            self.register_buffer("bar_borders", bars.bar_borders(cfg.predictive_bars).float(), persistent=False)
        self.screen = Screen(w, heads=cfg.screen_heads) if cfg.screen else None
        # every relevance scale starts at 1 (zero outputs): the model first computes what one without them does
        self.relevance = None
        if cfg.relevance and cfg.relevance_input == "null":
            self.relevance = nn.Linear(w, D)
            nn.init.zeros_(self.relevance.weight)
            nn.init.zeros_(self.relevance.bias)
        elif cfg.relevance:
            self.relevance = StatisticsRelevance()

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
            :class:`Outputs`: ``full`` ``(S, Q, 2 + cfg.predictive_bars)`` and ``first_stage``
            ``(S, Q, 2)`` (both read by :meth:`log_policy`), or None where not computed.
        """
        b = batch
        with torch.no_grad() if frozen else contextlib.nullcontext():
            memory, key_mask = self.encode_history(b.xh, b.yh, b.valid, b.d, b.cat)
            q = self.embed_candidates(b.xq, b.d, b.cat)
            logits = self.score(q, b.xq, memory, key_mask, b.xh, b.d, b.cat, yh=b.yh, valid=b.valid) if full else None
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
            ``(S, N, cfg.cand_width)``.
        """
        return self.cand_embed(self._inputs(x, d, cat))

    def encode_history(self, xh: torch.Tensor, yh: torch.Tensor, valid: torch.Tensor, d: torch.Tensor,
                       cat: torch.Tensor | None = None, features: torch.Tensor | None = None):
        """Encode the history as a set.

        Args:
            xh: ``(S, T, d_max)`` evaluated points; yh: ``(S, T)`` their values;
            valid: ``(S, T)`` bool mask of real (non-padding) entries; d: ``(S,)``;
            features: :func:`history_features` of ``yh`` and ``valid`` if already computed (None: computed here).

        Returns:
            memory ``(S, T+1, width)`` (null token first) and the additive key mask
            ``(S, 1, 1, T+1)``, or None when every entry is valid.
        """
        S, T, _ = xh.shape
        if features is None:
            features = history_features(yh, valid, self.cfg.value_features)
        tok = self.hist_embed(torch.cat([self._inputs(xh, d, cat), features], dim=-1))
        tok = torch.cat([self.null.expand(S, 1, -1), tok], dim=1)  # (S, T+1, w)
        key_mask = None
        if not bool(valid.all()):
            key_mask = F.pad(torch.where(valid, 0.0, -math.inf), (1, 0)).view(S, 1, 1, T + 1)
        uh = positions(xh, d, cat)
        uq = F.pad(uh, (0, 0, 1, 0))  # the null token, as a query, has no position: it sits at the origin
        mm = mismatch(xh, xh, d, cat)
        if mm is not None:
            mm = F.pad(mm, (0, 0, 1, 0))  # (S, 1, T+1, T): the null query has no mismatch either
        for blk in self.hist_blocks:
            tok = blk(tok, None, uq, uh, key_mask, mm)
        return self.ln_mem(tok), key_mask

    def relevance_scales(self, memory: torch.Tensor, xh: torch.Tensor, yh: torch.Tensor | None,
                         valid: torch.Tensor | None = None) -> torch.Tensor | None:
        """``(S, d_max)`` per-dimension factors of the candidate path's positions (:mod:`icee_bo.relevance`), each
        in ``[e^-3, e^3]``: the model's in-context counterpart of a GP's per-dimension lengthscales. Read from the
        null token's encoding of the history (``memory`` ``(S, T+1, width)``) or from the statistics of the
        history ``xh`` ``(S, T, d_max)``, ``yh`` ``(S, T)``, ``valid`` ``(S, T)`` (None: all), by
        ``cfg.relevance_input``. None for a model without ``cfg.relevance``."""
        if self.relevance is None:
            return None
        if self.cfg.relevance_input == "null":
            return bounded_scales(self.relevance(memory[:, 0]))
        if yh is None:
            raise ConfigError("a model whose relevance scales read the history's statistics needs its values yh")
        return bounded_scales(self.relevance(xh, yh, valid))

    def candidate_queries(self, q: torch.Tensor, xc: torch.Tensor, d: torch.Tensor,
                          cat: torch.Tensor | None = None, scale: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """The part of the candidate blocks' queries that does not depend on the history (a campaign computes it
        once; :meth:`score` otherwise does), from ``q`` ``(S, Q, cand_width)`` of :meth:`embed_candidates`, ``xc``
        ``(S, Q, d_max)``, ``d`` ``(S,)``: for the first block, whose input is ``q``, its augmented queries
        ``(S, h, Q, dh + max(d) + 2)``; for each later one their position part ``(S, h, Q, max(d) + 2)``.
        ``scale``: :meth:`relevance_scales` of the history, for a model with them (whose queries then depend on
        the history)."""
        uc = positions(xc, d, cat, scale)
        pos = [blk.attn.query_positions(uc) for blk in self.cand_blocks]
        first = self.cand_blocks[0]
        return (first.attn.queries(first.ln_q(q), pos[0]), *pos[1:])

    def score(self, q: torch.Tensor, xc: torch.Tensor, memory: torch.Tensor, key_mask: torch.Tensor | None,
              xh: torch.Tensor, d: torch.Tensor, cat: torch.Tensor | None = None,
              queries: tuple[torch.Tensor, ...] | None = None, yh: torch.Tensor | None = None,
              valid: torch.Tensor | None = None) -> torch.Tensor:
        """Logits of every candidate given the encoded history.

        Args:
            q: ``(S, Q, cand_width)`` from :meth:`embed_candidates`; xc: ``(S, Q, d_max)``;
            memory, key_mask: from :meth:`encode_history`; xh: ``(S, T, d_max)``; d: ``(S,)``;
            queries: :meth:`candidate_queries` of these candidates (None: computed here; a model with
                ``cfg.relevance`` always computes them, from the history's relevance scales);
            yh, valid: the history's values ``(S, T)`` and mask (None: all valid), which the relevance
                scales of ``cfg.relevance_input = "statistics"`` read.

        Returns:
            ``(S, Q, 2)`` logits for ``c = 1`` and ``c = 0``, followed (``cfg.predictive_bars = K``)
            by the ``K`` bar logits: ``(S, Q, 2 + K)``.
        """
        scale = self.relevance_scales(memory, xh, yh, valid)
        if scale is not None and queries is not None:
            raise ConfigError("a model with relevance scales (cfg.relevance) computes its candidate queries from the "
                              "history: precomputed queries cannot serve it")
        if queries is None:
            queries = self.candidate_queries(q, xc, d, cat, scale)
        uh = positions(xh, d, cat, scale)
        mm = mismatch(xc, xh, d, cat)
        for i, blk in enumerate(self.cand_blocks):
            q_aug = queries[0] if i == 0 else blk.attn.queries(blk.ln_q(q), queries[i])
            q = blk(q, memory, None, uh, key_mask, mm, q_aug=q_aug)
        h = self.ln_out(q)
        if self.bar_head is None:
            return self.head(h)
        return torch.cat([self.head(h), self.bar_head(h)], dim=-1)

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
        return self.screen.candidate_cache(self.screen.cand(q), positions(xc, d, cat))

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
        return self.screen(*cache, memory, positions(xh, d, cat), key_mask, mismatch(xc, xh, d, cat))

    def log_policy(self, logits: torch.Tensor, acquisition: str = "pi") -> torch.Tensor:
        """Log-scores to rank (greedy) or sample (``p ∝ exp``) candidates, from :meth:`score`'s output.

        ``"pi"``: ``log p(a | c=1, H)`` up to an additive constant (the ICEE policy, ∝ PI).
        ``"ei"``: ``log EI(a | H)`` (units of :func:`value_scale`), from the EI head.
        ``"pred-pi"``, ``"pred-ei"``: log PI and log EI read from the predictive bar distribution;
        ``"pred-ucb"``: minus its :data:`~icee_bo.bar_distribution.UCB_QUANTILE` quantile (an optimistic
        value; for ranking, not for sampling).

        Args:
            logits: ``(..., 2)``, or ``(..., 2 + K)`` for the ``"pred-*"`` rules.
            acquisition: one of :attr:`ModelConfig.acquisitions`.

        Returns:
            ``(...)``.
        """
        if acquisition in PREDICTIVE_ACQUISITIONS:
            if self.bar_head is None:
                raise ConfigError(f"This model has no predictive head; its acquisitions are {self.cfg.acquisitions}")
            if logits.shape[-1] != 2 + self.cfg.predictive_bars:
                raise ConfigError(f"{acquisition!r} needs the full model's outputs (2 + {self.cfg.predictive_bars}), "
                                  f"got {logits.shape[-1]}")
            bar = logits[..., 2:]
            if acquisition == "pred-pi":
                return bars.log_probability_of_improvement(bar, self.bar_borders)
            if acquisition == "pred-ei":
                return bars.log_expected_improvement(bar, self.bar_borders)
            return -bars.quantile(bar, self.bar_borders)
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
