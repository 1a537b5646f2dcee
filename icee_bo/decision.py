"""The decision routine: score candidates with an ICEE model and choose among them.

Everything that proposes a point with an ICEE model goes through here: ``Optimizer``,
``Campaign``, the BoTorch adapter and validation during training.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F

from icee_bo.core.params import is_int
from icee_bo.denormals import flush_denormals
from icee_bo.errors import DecisionError, InputError
from icee_bo.model import PREDICTIVE_ACQUISITIONS, ICEEModel

__all__ = ["CandidateScorer", "ScoringSettings", "check_scoring_settings", "auto_shortlist", "choose", "fantasy_history", "MODES",
           "intra_op_threads", "scoring_context", "auto_threads", "THREADS_LARGE_N"]

MODES = ("greedy", "sample")
# at and above this many candidates a decision uses torch's thread count; below it one thread.
# Measured on the quiet 2-core machine (benchmarks/results/v2/scale-threads-*.json, d = 2, t = 50):
# N = 1024: 5.8 ms with 1 thread, 4.5 ms with 2 (a wash within run-to-run noise); N = 8192: 34.6 vs
# 21.0 ms; N = 32768: 134 vs 93 ms. Under contention extra threads cost up to 60x (issue 13), so
# small sets, where they gain least, stay on one.
THREADS_LARGE_N = 4096
# shortlist="auto" (see auto_shortlist)
CASCADE_MIN_N = 512
SHORTLIST_MIN = 128
SHORTLIST_SQRT = 8.0
SCREEN_CHUNK = 2048
# the exact path keeps the candidate blocks' history-independent queries (CandidateScorer.queries) when they take at
# most this many bytes; above (about 7e5 candidates at d = 2 with two blocks) each decision recomputes them, chunk by
# chunk, so memory stays bounded by ``chunk`` (the cache gained 1.08x at N = 10^5; speed/levers.md, stop 38)
QUERY_CACHE_MAX_BYTES = 2**28


def auto_threads(n: int) -> int:
    """The ``threads="auto"`` rule for a decision over ``n`` candidates (ICEE and the GP baselines):
    one thread below :data:`THREADS_LARGE_N`, torch's current count above."""
    return 1 if n < THREADS_LARGE_N else torch.get_num_threads()


@contextlib.contextmanager
def intra_op_threads(threads: int | None):
    """Run the block with ``torch.set_num_threads(threads)``, restoring the previous count after.

    ``None`` leaves the count alone. (The count is process-wide: do not change it from two
    threads at once.)
    """
    if threads is None or threads == torch.get_num_threads():
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def scoring_context(threads: int | None):
    """What every model evaluation of a decision runs inside: ``threads`` intra-op threads
    (:func:`intra_op_threads`), denormal floats flushed to zero on the calling thread
    (:func:`~icee_bo.denormals.flush_denormals`: far keys' attention weights would otherwise fall into
    them) and no autograd."""
    with intra_op_threads(threads), flush_denormals(), torch.inference_mode():
        yield


_is_int = is_int  # the package's one "an integer, not a bool" rule (icee_bo.core.params)


class ScoringSettings(NamedTuple):
    """How a model scores candidates, checked once by :func:`check_scoring_settings`."""

    chunk: int
    acquisition: str
    threads: int | str | None
    shortlist: int | str | None


def check_scoring_settings(cfg, chunk, acquisition, threads, shortlist=None) -> ScoringSettings:
    """The one check of how a model scores candidates; returns the settings normalised (numpy
    integers become ``int``).

    Raises:
        InputError: ``chunk`` not a positive integer, an acquisition the model (``cfg``) lacks,
            ``threads`` not a positive integer, ``"auto"`` or None, or ``shortlist`` not None
            or a positive integer, or given for a model without a first-stage scorer.
    """
    if not (shortlist is None or shortlist == "auto" or (_is_int(shortlist) and shortlist >= 1)):
        raise InputError(f"shortlist must be None, 'auto' or a positive integer, got {shortlist!r}")
    if shortlist not in (None, "auto") and not cfg.screen:
        raise InputError("shortlist needs a model with a first-stage scorer (its config has screen = false)")
    if not _is_int(chunk) or chunk < 1:
        raise InputError(f"chunk must be a positive integer, got {chunk!r}")
    if acquisition not in cfg.acquisitions:
        raise InputError(f"acquisition must be one of {cfg.acquisitions} for this model, got {acquisition!r}")
    if not (threads is None or threads == "auto" or (_is_int(threads) and threads >= 1)):
        raise InputError(f"threads must be a positive integer, 'auto' or None, got {threads!r}")
    return ScoringSettings(int(chunk), acquisition, threads if threads in (None, "auto") else int(threads),
                           shortlist if shortlist in (None, "auto") else int(shortlist))


def auto_shortlist(n: int) -> int | None:
    """The cascade's shortlist for ``n`` candidates under ``shortlist="auto"``: None (the exact path)
    up to :data:`CASCADE_MIN_N`, else ``max(SHORTLIST_MIN, ceil(SHORTLIST_SQRT * sqrt(n)))``."""
    if n <= CASCADE_MIN_N:
        return None
    return max(SHORTLIST_MIN, math.ceil(SHORTLIST_SQRT * math.sqrt(n)))


class CandidateScorer:
    """Scores a fixed candidate set (per task) given histories; batched over B tasks.

    The candidates' own embeddings, and on the exact path the candidate blocks' history-independent
    queries (:meth:`~icee_bo.model.ICEEModel.candidate_queries`), do not depend on the history, so they
    are computed once here and reused at every step (bitwise the same scores; 1.1-1.2x faster at
    N = 1,024, ``benchmarks/results/speed/levers.md``). The queries take ``4 h (dh + L (max(d) + 2))``
    bytes per candidate (``h`` heads of width ``dh``, ``L`` candidate blocks: 384 at d = 2 for the shipped
    models), beside the embeddings' ``4 cand_width``; above :data:`QUERY_CACHE_MAX_BYTES` in all, or for a
    model whose queries read the history (``cfg.relevance``), they are recomputed in every decision instead.
    Both reflect the model's weights (and any autocast) when the scorer was built: build a new scorer after
    the weights change.

    Args:
        model: a trained :class:`ICEEModel` (put in eval mode here).
        x: ``(B, N, d)`` candidates already in the unit cube (``d <= d_max``).
        d: ``(B,)`` active dimensions per task when rows are zero-padded; default ``d``.
        chunk: candidates scored per forward pass (bounds memory for large N).
        acquisition: what the scores rank by, one of the model's ``cfg.acquisitions``.
        threads: intra-op threads per decision: an integer, None (torch's current setting), or
            ``"auto"`` (1 below :data:`THREADS_LARGE_N` candidates, torch's current count above).
        cat: ``(d,)`` or ``(B, d)`` bool flags of categorical dimensions (None: none).
        shortlist: the cascade. None scores every candidate with the full model (the exact path).
            An integer K: the model's first-stage scorer ranks every candidate, and only the K
            best (among those not in the history) get the full model's score; the others get the
            first stage's score shifted 30 nats below the lowest of the shortlist, so greedy
            choices come from the shortlist and a sample is a sample from the policy restricted
            to it (the rest keep at most ``e^-30`` of the mass each). No effect when ``N <= K``.
            ``"auto"``: K from :func:`auto_shortlist` (the exact path for small sets).
    """

    def __init__(self, model: ICEEModel, x: torch.Tensor, d: torch.Tensor | None = None, chunk: int = 16384,
                 acquisition: str = "pi", threads: int | str | None = None, cat: torch.Tensor | None = None,
                 shortlist: int | None = None, settings: ScoringSettings | None = None):
        if settings is None:  # called directly: check here; an Optimizer passes the settings it checked
            settings = check_scoring_settings(model.cfg, chunk, acquisition, threads, shortlist)
        chunk, acquisition, threads, shortlist = settings
        self.model = model.eval() if model.training else model  # eval() walks every module: only when needed
        self.acquisition = acquisition
        p = next(model.parameters())
        B, N, width = x.shape
        D = model.cfg.d_max
        if width > D:
            raise InputError(f"Candidates have {width} dimensions, but the model supports at most d_max={D}")
        self.x = torch.zeros(B, N, D, dtype=p.dtype, device=p.device)
        self.x[..., :width] = torch.as_tensor(x, dtype=p.dtype, device=p.device)
        d = torch.full((B,), width, dtype=torch.long) if d is None else torch.as_tensor(d, dtype=torch.long)
        self.d = d.to(p.device)
        self.cat = None
        if cat is not None:
            c = torch.as_tensor(cat, dtype=torch.bool, device=p.device)
            c = c.expand(B, -1) if c.ndim == 1 else c
            if c.shape != (B, width):
                raise InputError(f"cat must have shape ({width},) or ({B}, {width}), got {tuple(c.shape)}")
            if bool(c.any()):
                self.cat = F.pad(c, (0, D - width))
        self.chunk = chunk
        n = x.shape[1]
        if shortlist == "auto":
            shortlist = auto_shortlist(n) if model.cfg.screen else None
        self.shortlist = shortlist
        # "auto": one thread for small sets; for large ones every thread torch may use here (all cores
        # by default, 1 inside a benchmark worker that was limited to one)
        self.threads = auto_threads(n) if threads == "auto" else threads
        with scoring_context(self.threads):
            self.q = model.embed_candidates(self.x, self.d, self.cat)  # (B, N, cand_width), once per campaign
            # the first stage's candidate features, when it may run
            self.cascade = shortlist is not None and shortlist < N
            self.c = model.screen_features(self.q, self.x, self.d, self.cat) if self.cascade else None
            # the exact path's history-independent queries, in the chunks that log_scores_at scores (None: each
            # decision computes them)
            starts = range(0, N, chunk)
            cfg = model.cfg
            size = 4 * B * N * cfg.heads * (cfg.cand_width // cfg.heads + cfg.candidate_layers * (int(self.d.max()) + 2))
            recompute = self.cascade or cfg.relevance or size > QUERY_CACHE_MAX_BYTES  # relevance: they read the history
            self.queries = [None] * len(starts) if recompute else [
                model.candidate_queries(self.q[:, s:s + chunk], self.x[:, s:s + chunk], self.d, self.cat) for s in starts]

    @property
    def _screen_acquisition(self) -> str:
        """What the first stage shortlists by: the acquisition, or for a predictive rule (the first
        stage has no bar distribution) the policy head it approximates: EI for ``"pred-ei"`` where
        the model has an EI head, else PI."""
        a = self.acquisition
        if a in PREDICTIVE_ACQUISITIONS:
            return "ei" if a == "pred-ei" and self.model.cfg.ei_head else "pi"
        return a

    @property
    def n(self) -> int:
        return self.x.shape[1]

    def log_scores(self, index: torch.Tensor, y: torch.Tensor, timings: dict | None = None) -> torch.Tensor:
        """Log-scores of every candidate: ``log p(a | c=1, H)`` up to a constant, or ``log EI``.

        Args:
            index: ``(B, t)`` int64 evaluated candidates (t >= 1).
            y: ``(B, t)`` their values, lower is better (kept in float64 until standardised).

        Returns:
            ``(B, N)`` float32 scores (evaluated candidates are not masked here).
        """
        dev = self.x.device
        index = torch.as_tensor(index, dtype=torch.long, device=dev)
        if index.ndim != 2 or index.shape[1] < 1:
            raise InputError(f"Need index of shape (B, t>=1), got {tuple(index.shape)}")
        xh = torch.gather(self.x, 1, index.unsqueeze(-1).expand(-1, -1, self.x.shape[-1]))  # (B, t, D)
        return self.log_scores_at(xh, y, timings, index)

    def _first_stage(self, out: torch.Tensor, memory, key_mask, xh: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Fill ``out`` ``(B, N)`` with the first stage's log-scores of every candidate."""
        m, (q_aug, c1) = self.model, self.c
        step = min(self.chunk, SCREEN_CHUNK)  # small chunks keep the (h, chunk, t) logits in cache
        for s in range(0, self.n, step):
            sl = slice(s, s + step)
            logits = m.score_screen((q_aug[:, :, sl], c1[:, sl]), self.x[:, sl], memory, key_mask, xh, self.d, self.cat, y)
            out[:, sl] = m.log_policy(logits, self._screen_acquisition)
        return out

    def first_stage_log_scores(self, index: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """``(B, N)`` log-scores of the first stage alone (what the cascade shortlists by), for the
        history ``index``, ``y`` as in :meth:`log_scores`; needs a model with a first stage."""
        if self.c is None:
            with scoring_context(self.threads):
                self.c = self.model.screen_features(self.q, self.x, self.d, self.cat)
        index = torch.as_tensor(index, dtype=torch.long, device=self.x.device)
        xh = torch.gather(self.x, 1, index.unsqueeze(-1).expand(-1, -1, self.x.shape[-1]))
        y = torch.as_tensor(y, device=self.x.device).to(torch.float64)
        with scoring_context(self.threads):
            memory, key_mask = self.model.encode_history(xh, y, torch.ones(y.shape, dtype=torch.bool, device=y.device),
                                                         self.d, self.cat)
            return self._first_stage(torch.full(self.x.shape[:2], math.nan, device=self.x.device), memory, key_mask, xh, y)

    def log_scores_at(self, xh: torch.Tensor, y: torch.Tensor, timings: dict | None = None,
                      index: torch.Tensor | None = None) -> torch.Tensor:
        """As :meth:`log_scores`, with the history given by its points ``xh`` ``(B, t, d)``
        (unit cube; zero-padded here to ``d_max``) instead of candidate indices (``index``, if
        known, keeps them out of a shortlist). If ``timings`` is a dict, the seconds spent encoding
        the history, on the candidate path and (cascade) on the first stage are added to it (keys
        ``"encode"``, ``"candidates"``, ``"screen"``)."""
        dev = self.x.device
        xh = torch.as_tensor(xh, dtype=self.x.dtype, device=dev)
        if xh.shape[-1] < self.x.shape[-1]:
            xh = F.pad(xh, (0, self.x.shape[-1] - xh.shape[-1]))
        y = torch.as_tensor(y, device=dev)
        y = y.to(torch.float64) if y.is_floating_point() else y.double()
        if y.shape != xh.shape[:2]:
            raise InputError(f"Need a history of equal lengths, got points {tuple(xh.shape)} and values {tuple(y.shape)}")
        valid = torch.ones(y.shape, dtype=torch.bool, device=dev)
        out = torch.full(self.x.shape[:2], math.nan, device=dev)  # any entry left unscored fails the finite check
        m = self.model
        with scoring_context(self.threads):
            t0 = time.perf_counter()
            memory, key_mask = m.encode_history(xh, y, valid, self.d, self.cat)
            t1 = time.perf_counter()
            if not self.cascade:
                for s, queries in zip(range(0, self.n, self.chunk), self.queries, strict=True):
                    sl = slice(s, s + self.chunk)
                    logits = m.score(self.q[:, sl], self.x[:, sl], memory, key_mask, xh, self.d, self.cat, queries, y)
                    out[:, sl] = m.log_policy(logits, self.acquisition)
                t2 = t1
            else:
                self._first_stage(out, memory, key_mask, xh, y)
                first = out if index is None else out.scatter(1, torch.as_tensor(index, device=dev), -math.inf)
                top = torch.topk(first, self.shortlist, dim=1).indices  # (B, K)
                t2 = time.perf_counter()
                pick = lambda v: torch.gather(v, 1, top.unsqueeze(-1).expand(-1, -1, v.shape[-1]))
                logits = m.score(pick(self.q), pick(self.x), memory, key_mask, xh, self.d, self.cat, yh=y)
                full = m.log_policy(logits, self.acquisition)  # (B, K)
                # the rest: at least 30 nats below the shortlist, in the first stage's order
                shift = first.amax(1, keepdim=True) - full.amin(1, keepdim=True) + 30.0
                out = (out - shift).scatter(1, top, full)
        if timings is not None:
            timings["encode"] = timings.get("encode", 0.0) + t1 - t0
            if self.cascade:
                timings["screen"] = timings.get("screen", 0.0) + t2 - t1
            timings["candidates"] = timings.get("candidates", 0.0) + time.perf_counter() - t2
        return out


def fantasy_history(index, y, pending) -> tuple:
    """The history with ``pending`` points imputed at the incumbent value ("constant liar").

    Args:
        index: ``(t,)`` evaluated indices (or ``(t, d)`` points); y: ``(t,)`` values;
        pending: ``(p,)`` indices (or ``(p, d)`` points) asked but not yet told.

    Returns:
        ``(index', y')`` with the pending entries appended; ``y'`` repeats ``min(y)`` for them.
    """
    index, y, pending = np.asarray(index), np.asarray(y, dtype=np.float64), np.asarray(pending)
    if len(pending) == 0:
        return index, y
    return np.concatenate([index, pending.astype(index.dtype)]), np.concatenate([y, np.full(len(pending), y.min())])


def choose(log_scores: torch.Tensor, excluded: torch.Tensor, mode: str, gen: torch.Generator | None, q: int = 1) -> torch.Tensor:
    """Pick ``q`` distinct candidates per row.

    ``greedy`` takes the top-q scores; ``sample`` draws from ``p ∝ exp(score)`` without
    replacement (successive sampling: each draw renormalises over what is left), which
    is exact for the Gumbel-top-q trick used here.

    Args:
        log_scores: ``(B, N)``; excluded: ``(B, N)`` bool (evaluated or pending);
        mode: one of :data:`MODES`; gen: random stream for ``sample``; q: points per row.

    Returns:
        ``(B, q)`` int64 indices.

    Raises:
        DecisionError: a score of a candidate that may be chosen is NaN or infinite.
    """
    if mode not in MODES:
        raise InputError(f"mode must be one of {MODES}, got {mode!r}")
    excluded = excluded.to(log_scores.device)  # the campaign's mask lives on the CPU; the scores may not
    free = (~excluded).sum(1)
    if int(free.min()) < q:
        raise InputError(f"Asked for {q} points but only {int(free.min())} candidates remain")
    bad = ~torch.isfinite(log_scores) & ~excluded
    if bool(bad.any()):
        # topk over NaN would return indices 0, 1, 2, ...: a silent scan in index order
        raise DecisionError(f"{int(bad.sum())} candidate scores are NaN or infinite (first at index "
                            f"{int(bad.nonzero()[0, -1])}); the model or its inputs are broken, so nothing was chosen")
    s = log_scores.float().masked_fill(excluded, -math.inf)
    if mode == "sample":
        u = torch.rand(s.shape, generator=gen).to(s.device)
        gumbel = -torch.log(-torch.log(u.clamp(1e-20, 1.0 - 1e-7)))
        s = s + gumbel
    return torch.topk(s, q, dim=1).indices
