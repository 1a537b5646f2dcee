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

History tokens carry order-invariant features only (:mod:`icee_bo.value_features`); the
return-to-go of past evaluations is a function of their order and carries no information about
PI given the set, so it is a training target here, not an input. The layers are in
:mod:`icee_bo.attention`.

A model with ``cfg.screen`` also has a *first stage* (:mod:`icee_bo.first_stage`), a cheap
scorer that the *cascade* (:class:`icee_bo.decision.CandidateScorer` with a ``shortlist``) runs
on every candidate before the full model scores the best few. :meth:`ICEEModel.forward` is
the pass the training loss takes; the scorer runs the same steps with the candidates' part
cached.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from icee_bo import bar_distribution as bars
from icee_bo.attention import Block, mismatch, positions
from icee_bo.errors import ConfigError
from icee_bo.first_stage import Screen
from icee_bo.value_features import N_HIST_FEATURES, VALUE_FEATURES, history_features
from icee_bo.values import standardize, value_scale

__all__ = ["ModelConfig", "ICEEModel", "history_features", "standardize", "value_scale", "SCORE_RULES",
           "VALUE_FEATURES", "ACQUISITIONS", "PREDICTIVE_ACQUISITIONS", "RANK_ONLY"]

SCORE_RULES = ("logsigmoid", "logit")
ACQUISITIONS = ("pi", "ei")
PREDICTIVE_ACQUISITIONS = ("pred-pi", "pred-ei", "pred-ucb")  # read from the bar distribution
RANK_ONLY = ("pred-ucb",)  # scores that are not log-probabilities: greedy decisions only
EI_OUTPUTS = ("softplus", "log")  # what the model's scores rank by: probability or expected improvement


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`ICEEModel`.

    Attributes:
        d_max: largest input dimension; inputs are zero-padded to it.
        width: model width (the history encoder's, and the candidate path's unless ``candidate_width`` is set).
        candidate_width: the candidate path's width (0: ``width``); its keys and values are projected from the
            encoder's width. The candidate path's cost grows with N and the encoder's does not (issue 20); at
            N = 1,024 its block count mattered more than its width (``benchmarks/results/speed/lite-2d.md``).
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
            as in Gaussian-copula BO) or ``"robust+rank"`` (``"z+rank"`` with the z-score replaced by
            a clipped asinh of the median/MAD z-score, which one outlier cannot collapse;
            :func:`icee_bo.value_features.robust_z`).
        categorical: the model reads a per-dimension categorical flag; along a flagged
            dimension the distance bias counts a mismatch of levels (0 or 1, as a continuous
            dimension's largest squared distance) instead of the squared coordinate difference,
            and the coordinate itself (an arbitrary code) is not an input, so decisions do not
            depend on how the levels are numbered.
        screen: the model has a first stage (:class:`icee_bo.first_stage.Screen`): a narrow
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
        predictive_bars: ``K > 0``: the model also outputs a predictive distribution of each
            candidate's observed value, ``K`` logits of a bar distribution
            (:mod:`icee_bo.bar_distribution`), trained by its log-likelihood, and can rank by the
            PI, EI or lower quantile read from it (:data:`PREDICTIVE_ACQUISITIONS`); 0: none.
        acquisition: the rule the optimiser uses by default, one of :attr:`acquisitions`
            (``"ei"`` needs ``ei_head``, the ``"pred-*"`` rules ``predictive_bars``).
    """

    d_max: int = 8
    width: int = 64
    candidate_width: int = 0
    heads: int = 4
    history_layers: int = 3
    candidate_layers: int = 2
    mlp_ratio: int = 2
    score_rule: str = "logsigmoid"
    value_features: str = "z"
    ei_head: bool = False
    ei_output: str = "softplus"
    acquisition: str = "pi"
    predictive_bars: int = 0
    categorical: bool = False
    screen: bool = False
    screen_heads: int = 4
    screen_keys: int = 0

    def __post_init__(self) -> None:
        if self.width % self.heads or self.cand_width % self.heads:
            raise ConfigError(f"width and candidate_width must be divisible by heads, got {self.width=}, "
                              f"{self.candidate_width=}, {self.heads=}")
        if self.candidate_width < 0:
            raise ConfigError(f"candidate_width must be >= 0 (0: width), got {self.candidate_width}")
        if self.screen and self.cand_width != self.width:
            raise ConfigError("a first stage (screen = true) reads candidate states of the model's width: "
                              f"candidate_width must be 0 or {self.width}, got {self.candidate_width}")
        if self.score_rule not in SCORE_RULES:
            raise ConfigError(f"score_rule must be one of {SCORE_RULES}, got {self.score_rule!r}")
        if self.predictive_bars < 0 or self.predictive_bars == 1:
            raise ConfigError(f"predictive_bars must be 0 (none) or at least 2, got {self.predictive_bars}")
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
    def cand_width(self) -> int:
        """The candidate path's width."""
        return self.candidate_width or self.width

    @property
    def acquisitions(self) -> tuple[str, ...]:
        """The rules this model can rank candidates by."""
        own = ACQUISITIONS if self.ei_head else ("pi",)
        return own + (PREDICTIVE_ACQUISITIONS if self.predictive_bars else ())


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
            ``(S, N, cfg.cand_width)``.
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
        uh = positions(xh, d, cat)
        uq = F.pad(uh, (0, 0, 1, 0))  # the null token, as a query, has no position: it sits at the origin
        mm = mismatch(xh, xh, d, cat)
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
            ``(S, Q, 2)`` logits for ``c = 1`` and ``c = 0``, followed (``cfg.predictive_bars = K``)
            by the ``K`` bar logits: ``(S, Q, 2 + K)``.
        """
        uc, uh = positions(xc, d, cat), positions(xh, d, cat)
        mm = mismatch(xc, xh, d, cat)
        for blk in self.cand_blocks:
            q = blk(q, memory, uc, uh, key_mask, mm)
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
