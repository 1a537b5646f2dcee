import math

import pytest
import torch

from icee_bo.decision import CandidateScorer, choose


def _scores(model, x, idx, y):
    return CandidateScorer(model, x.unsqueeze(0)).log_scores(idx.view(1, -1), y.view(1, -1))[0]


def test_candidate_score_independent_of_other_candidates(tiny_model):
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(60, 3, generator=gen)
    idx = torch.tensor([3, 10, 20, 7])
    y = torch.randn(4, generator=gen)
    full = _scores(tiny_model, x, idx, y)
    # keep the history rows and a subset of the others, in another order
    keep = torch.tensor([3, 10, 20, 7, 50, 1, 33])
    sub = _scores(tiny_model, x[keep], torch.arange(4), y)
    assert torch.allclose(sub, full[keep], atol=1e-5)
    # adding new candidates changes nothing for the old ones
    more = torch.cat([x, torch.rand(500, 3, generator=gen)])
    assert torch.allclose(_scores(tiny_model, more, idx, y)[:60], full, atol=1e-5)


def test_history_order_invariance(tiny_model):
    gen = torch.Generator().manual_seed(1)
    x = torch.rand(80, 2, generator=gen)
    idx = torch.tensor([5, 9, 40, 41, 70, 2])
    y = torch.randn(6, generator=gen)
    perm = torch.randperm(6, generator=gen)
    a = _scores(tiny_model, x, idx, y)
    b = _scores(tiny_model, x, idx[perm], y[perm])
    assert torch.allclose(a, b, atol=1e-5)


def test_affine_invariance_of_values(tiny_model):
    x = torch.rand(50, 2, generator=torch.Generator().manual_seed(2))
    idx = torch.tensor([1, 2, 3])
    y = torch.tensor([0.3, -1.0, 2.0])
    assert torch.allclose(_scores(tiny_model, x, idx, y), _scores(tiny_model, x, idx, 7.0 * y - 3.0), atol=1e-4)


def test_padding_mask_matches_unpadded(tiny_model):
    gen = torch.Generator().manual_seed(3)
    D = tiny_model.cfg.d_max
    x = torch.zeros(1, 30, D)
    x[..., :2] = torch.rand(1, 30, 2, generator=gen)
    d = torch.tensor([2])
    xh, yh = x[:, :5], torch.randn(1, 5, generator=gen)
    q = tiny_model.embed_candidates(x, d)
    with torch.no_grad():
        m1, k1 = tiny_model.encode_history(xh, yh, torch.ones(1, 5, dtype=torch.bool), d)
        s1 = tiny_model.score(q, x, m1, k1, xh, d)
        # pad the history with 3 junk entries marked invalid
        xh2 = torch.cat([xh, torch.rand(1, 3, D, generator=gen)], 1)
        yh2 = torch.cat([yh, torch.randn(1, 3, generator=gen) * 100], 1)
        valid = torch.tensor([[True] * 5 + [False] * 3])
        m2, k2 = tiny_model.encode_history(xh2, yh2, valid, d)
        s2 = tiny_model.score(q, x, m2, k2, xh2, d)
    assert torch.allclose(s1, s2, atol=1e-5)


def test_choose_never_picks_excluded():
    gen = torch.Generator().manual_seed(0)
    s = torch.randn(3, 20, generator=gen)
    excl = torch.zeros(3, 20, dtype=torch.bool)
    excl[:, :15] = True
    for mode in ("greedy", "sample"):
        out = choose(s, excl, mode, gen, q=5)
        assert out.min() >= 15 and all(len(set(r.tolist())) == 5 for r in out)



_CACHE_CASES = {  # architectures the cached queries must serve: blocks, a narrow candidate path, bars, categorical
    "two-blocks": dict(candidate_layers=2, ei_head=True),
    "one-block-narrow": dict(candidate_layers=1, candidate_width=16, ei_head=True),
    "three-blocks-bars": dict(candidate_layers=3, predictive_bars=8),
    "categorical": dict(candidate_layers=2, categorical=True, ei_head=True),
}


@pytest.mark.parametrize("case", sorted(_CACHE_CASES))
def test_scorer_with_cached_queries_matches_the_models_own_pass(case):
    """The scorer computes the candidate path's history-independent queries once per campaign
    (ICEEModel.candidate_queries); its scores must be bitwise those of forward() and of the blocks'
    own attention (each block normalising its input and building its queries itself), at every
    block and in every chunk, for two tasks of different d; the queries' formula is the one the
    attention had before the split; and the scores must come from the cache."""
    from types import SimpleNamespace

    import torch.nn.functional as F

    from icee_bo.attention import mismatch, positions
    from icee_bo.model import ICEEModel, ModelConfig

    kw = _CACHE_CASES[case]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        model = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, **kw)).eval()
        for blk in model.cand_blocks:  # distance scales of their own per block, as training leaves them
            blk.attn.raw_scale.data.uniform_(0.5, 30.0)
    gen = torch.Generator().manual_seed(4)
    x = torch.rand(2, 300, 3, generator=gen)
    d = torch.tensor([2, 3])
    x[0, :, 2] = 0.0  # the first task has two dimensions
    cat = None
    if kw.get("categorical"):
        x[..., 1] = torch.randint(0, 3, (2, 300), generator=gen) / 2.0
        cat = torch.tensor([False, True, False])
    idx = torch.tensor([[3, 10, 20, 7, 150], [1, 2, 250, 9, 40]])
    y = torch.randn(2, 5, generator=gen, dtype=torch.float64)
    xp = F.pad(x, (0, model.cfg.d_max - 3))
    catp = None if cat is None else F.pad(cat, (0, model.cfg.d_max - 3)).expand(2, -1)
    xh = torch.gather(xp, 1, idx.unsqueeze(-1).expand(-1, -1, xp.shape[-1]))
    batch = SimpleNamespace(xh=xh, yh=y, valid=torch.ones(2, 5, dtype=torch.bool), xq=xp, d=d, cat=catp)
    acqs = model.cfg.acquisitions
    with torch.inference_mode():
        logits = model(batch, full=True, first_stage=False).full
        memory, key_mask = model.encode_history(xh, y, batch.valid, d, catp)
        h, uc, uh = model.embed_candidates(xp, d, catp), positions(xp, d, catp), positions(xh, d, catp)
        mm = mismatch(xp, xh, d, catp)
        for blk in model.cand_blocks:
            a = blk.attn  # the augmented queries as the attention built them before the split
            s = torch.nn.functional.softplus(a.raw_scale).view(1, a.heads, 1, 1)
            dh = blk.ln_q.normalized_shape[0] // a.heads
            q = a.q(blk.ln_q(h)).view(2, 300, a.heads, dh).transpose(1, 2) * dh**-0.5
            uq2 = uc.square().sum(-1, keepdim=True).unsqueeze(1)
            old = torch.cat([q, (2 * s) * uc.unsqueeze(1), torch.ones_like(uq2).expand(2, a.heads, 300, 1), s * uq2], -1)
            assert torch.equal(a.queries(blk.ln_q(h), a.query_positions(uc)), old)
            h = blk(h, memory, uc, uh, key_mask, mm)
        own = model.head(model.ln_out(h))
        assert torch.equal(own, logits[..., :2])
    for acq in acqs:
        scores = model.log_policy(logits, acq)
        scorer = CandidateScorer(model, x, d=d, acquisition=acq, cat=cat)
        assert len(scorer.queries) == 1 and len(scorer.queries[0]) == model.cfg.candidate_layers
        assert torch.equal(scorer.log_scores(idx, y), scores)
        chunked = CandidateScorer(model, x, d=d, acquisition=acq, chunk=128, cat=cat)
        assert len(chunked.queries) == 3
        assert torch.allclose(chunked.log_scores(idx, y), scores, atol=1e-5, rtol=0)
        first, *rest = scorer.queries[0]  # a changed cache must change the scores: they come from it
        scorer.queries[0] = (first, *rest[:-1], 2.0 * rest[-1]) if rest else (2.0 * first,)
        assert not torch.allclose(scorer.log_scores(idx, y), scores, atol=1e-3)


def test_scorer_recomputes_queries_above_the_cache_budget(monkeypatch, tiny_model):
    """Above QUERY_CACHE_MAX_BYTES the exact path keeps no queries and computes them in each decision:
    the same scores, memory bounded by the chunk."""
    import icee_bo.decision as decision

    gen = torch.Generator().manual_seed(5)
    x = torch.rand(1, 200, 3, generator=gen)
    idx, y = torch.tensor([[4, 8, 15]]), torch.randn(1, 3, generator=gen, dtype=torch.float64)
    cached = CandidateScorer(tiny_model, x)
    monkeypatch.setattr(decision, "QUERY_CACHE_MAX_BYTES", 1000)
    fresh = CandidateScorer(tiny_model, x)
    assert cached.queries[0] is not None and fresh.queries == [None]
    assert torch.equal(fresh.log_scores(idx, y), cached.log_scores(idx, y))


def _relevance_pair(relevance_input: str = "null"):
    """A model without relevance scales and the same model with them (warm-started: every scale 1)."""
    import dataclasses

    from icee_bo.model import ICEEModel, ModelConfig
    from icee_bo.warm_start import warm_start

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(6)
        plain = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=2, ei_head=True)).eval()
        for blk in plain.cand_blocks:
            blk.attn.raw_scale.data.uniform_(5.0, 60.0)  # sharp distance biases: positions matter
        scaled = ICEEModel(dataclasses.replace(plain.cfg, relevance=True, relevance_input=relevance_input)).eval()
    fresh = warm_start(scaled, plain)
    assert fresh and all(name.startswith("relevance.") for name in fresh)
    return plain, scaled


@pytest.mark.parametrize("relevance_input", ["null", "statistics"])
def test_relevance_scales_start_as_the_model_without_them_and_weigh_dimensions(monkeypatch, relevance_input):
    """cfg.relevance: a warm start from a model without scales decides bitwise as it does (every scale 1), in
    the scorer and in forward(); the scorer keeps no queries for it (they depend on the history); with scales r
    its candidate path is the plain one's with every position (candidates' and history points') multiplied by r,
    dimension by dimension; and the scales come from the history (another history, other scales)."""
    from types import SimpleNamespace

    import torch.nn.functional as F

    import icee_bo.model as model_module

    plain, scaled = _relevance_pair(relevance_input)
    gen = torch.Generator().manual_seed(7)
    x = torch.rand(1, 300, 2, generator=gen)
    x[..., 1] = x[..., 1] ** 3  # the two dimensions' statistics differ
    idx, y = torch.tensor([[3, 50, 120, 7, 220, 90, 11, 260]]), torch.randn(1, 8, generator=gen, dtype=torch.float64)
    for acq in ("pi", "ei"):
        a = CandidateScorer(plain, x, acquisition=acq).log_scores(idx, y)
        s = CandidateScorer(scaled, x, acquisition=acq)
        assert s.queries == [None]
        assert torch.equal(s.log_scores(idx, y), a)
    xp = F.pad(x, (0, plain.cfg.d_max - 2))
    xh = xp[:, idx[0]]
    valid = torch.ones(1, 8, dtype=torch.bool)
    batch = SimpleNamespace(xh=xh, yh=y, valid=valid, xq=xp, d=torch.tensor([2]), cat=None)
    with torch.inference_mode():
        assert torch.equal(scaled(batch).full, plain(batch).full)
    with torch.no_grad():
        for p in scaled.relevance.parameters():
            p.normal_(0.0, 2.0, generator=gen)
    with torch.inference_mode():
        memory, mask = plain.encode_history(xh, y, valid, batch.d)  # the encoder is the same in both
        r = scaled.relevance_scales(memory, xh, y, valid)
        assert r.shape == (1, plain.cfg.d_max) and not torch.allclose(r[0, 0], r[0, 1], rtol=0.05)
        assert bool(((r >= math.exp(-3) - 1e-6) & (r <= math.exp(3) + 1e-6)).all())
        q = plain.embed_candidates(xp, batch.d)
        mine = scaled.score(q, xp, memory, mask, xh, batch.d, yh=y, valid=valid)
        positions = model_module.positions  # the plain model with every position of its candidate path scaled by r
        monkeypatch.setattr(model_module, "positions", lambda x, d, cat, scale=None: positions(x, d, cat) * r[:, None, :2])
        assert torch.allclose(plain.score(q, xp, memory, mask, xh, batch.d), mine, atol=1e-5, rtol=0)
        monkeypatch.undo()
        assert not torch.allclose(plain.score(q, xp, memory, mask, xh, batch.d), mine, atol=1e-2)
        other = -y if relevance_input == "statistics" else torch.randn(1, 8, generator=gen, dtype=torch.float64)
        r2 = scaled.relevance_scales(plain.encode_history(xh, other, valid, batch.d)[0], xh, other, valid)
    assert not torch.allclose(r, r2)


def test_relevance_scales_refuse_precomputed_queries_a_missing_history_and_a_first_stage():
    from icee_bo.errors import ConfigError
    from icee_bo.model import ModelConfig

    for relevance_input in ("null", "statistics"):
        plain, scaled = _relevance_pair(relevance_input)
        d, x = torch.tensor([2]), F_pad(torch.rand(1, 50, 2), plain.cfg.d_max)
        q = plain.embed_candidates(x, d)
        queries = plain.candidate_queries(q, x, d)
        xh, yh, valid = x[:, :4], torch.randn(1, 4, dtype=torch.float64), torch.ones(1, 4, dtype=torch.bool)
        memory, mask = scaled.encode_history(xh, yh, valid, d)
        with pytest.raises(ConfigError, match="precomputed queries"):
            scaled.score(q, x, memory, mask, xh, d, None, queries, yh)
    with pytest.raises(ConfigError, match="needs its values"):
        scaled.score(q, x, memory, mask, xh, d)
    with pytest.raises(ConfigError, match="first stage"):
        ModelConfig(screen=True, relevance=True)
    with pytest.raises(ConfigError, match="relevance_input"):
        ModelConfig(relevance=True, relevance_input="nul")


def test_dimension_statistics_read_ranks_trends_and_padding():
    """The relevance statistics: a dimension the values rise along has a trend correlation near 1, one they fall
    along near -1, a constant one 0, and a bowl around the incumbent shows in the other two; a monotone transform of
    the values, and padded rows of junk, change nothing."""
    from icee_bo.relevance import dimension_statistics

    gen = torch.Generator().manual_seed(8)
    x = torch.rand(2, 40, 4, generator=gen)
    x[..., 3] = 0.5  # constant
    y = (3 * x[..., 0] - x[..., 1] + 4 * (x[..., 2] - 0.5).square()).double()
    st = dimension_statistics(x, y, None)
    assert st.shape == (2, 4, 5)
    assert bool((st[:, 0, 0] > 0.8).all()) and bool((st[:, 1, 0] < -0.1).all())
    assert bool((st[:, 3, :4] == 0).all())
    assert bool((st[:, 2, 1] > 0.3).all()) and bool((st[:, 2, 2] > 0.3).all())  # the bowl: away and squared
    assert torch.allclose(st[..., 4], torch.full((2, 4), math.log(40) / math.log(100)))
    assert torch.allclose(dimension_statistics(x, torch.exp(5 * y) - 7, None), st, atol=1e-6)
    junk_x = torch.cat([x, torch.rand(2, 9, 4, generator=gen)], 1)
    junk_y = torch.cat([y, -100 * torch.rand(2, 9, generator=gen, dtype=torch.float64)], 1)
    valid = torch.cat([torch.ones(2, 40, dtype=torch.bool), torch.zeros(2, 9, dtype=torch.bool)], 1)
    assert torch.allclose(dimension_statistics(junk_x, junk_y, valid), st, atol=1e-6)


def F_pad(x, width):
    return torch.nn.functional.pad(x, (0, width - x.shape[-1]))
