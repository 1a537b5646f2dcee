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


def test_scorer_with_cached_queries_matches_the_models_own_pass():
    """The scorer computes the candidate path's history-independent queries once per campaign
    (ICEEModel.candidate_queries); its scores must be bitwise those of forward() and of the blocks'
    own attention (each block normalising its input and building its queries itself), at every
    block (two here) and in every chunk."""
    from types import SimpleNamespace

    from icee_bo.attention import positions
    from icee_bo.model import ICEEModel, ModelConfig

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(3)
        model = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=2, ei_head=True)).eval()
        for blk in model.cand_blocks:  # distance scales of their own per block, as training leaves them
            blk.attn.raw_scale.data.uniform_(0.5, 30.0)
    gen = torch.Generator().manual_seed(4)
    x = torch.rand(1, 300, 3, generator=gen)
    idx = torch.tensor([[3, 10, 20, 7, 150]])
    y = torch.randn(1, 5, generator=gen, dtype=torch.float64)
    xp = torch.nn.functional.pad(x, (0, model.cfg.d_max - 3))
    batch = SimpleNamespace(xh=xp[:, idx[0]], yh=y, valid=torch.ones(1, 5, dtype=torch.bool), xq=xp,
                            d=torch.tensor([3]), cat=None)
    with torch.inference_mode():
        logits = model(batch, full=True, first_stage=False).full
        memory, key_mask = model.encode_history(batch.xh, y, batch.valid, batch.d)
        h, uc, uh = model.embed_candidates(xp, batch.d), positions(xp, batch.d, None), positions(batch.xh, batch.d, None)
        for blk in model.cand_blocks:
            h = blk(h, memory, uc, uh, key_mask)
        assert torch.equal(model.head(model.ln_out(h)), logits)
    for acq in ("pi", "ei"):
        own = model.log_policy(logits, acq)
        scorer = CandidateScorer(model, x, acquisition=acq)
        assert scorer.queries is not None and len(scorer.queries[0]) == 2
        assert torch.equal(scorer.log_scores(idx, y), own)
        chunked = CandidateScorer(model, x, acquisition=acq, chunk=128).log_scores(idx, y)
        assert torch.allclose(chunked, own, atol=1e-5, rtol=0)
