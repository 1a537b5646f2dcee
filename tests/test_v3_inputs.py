"""Categorical inputs, rank-only value features, the first-stage cascade and warm starts."""

import dataclasses

import numpy as np
import pytest
import torch

from icee_bo import Campaign, Optimizer
from icee_bo.decision import CandidateScorer, choose
from icee_bo.errors import ConfigError, InputError
from icee_bo.attention import mismatch as _mismatch
from icee_bo.model import ICEEModel, ModelConfig
from icee_bo.priors import GPPriorConfig, kernel_matrix, sample_gp_tasks
from icee_bo.warm_start import warm_start


def _model(**kw) -> ICEEModel:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        cfg = dict(d_max=6, width=32, heads=2, history_layers=1, candidate_layers=1, categorical=True,
                   value_features="rank", screen=True, ei_head=True, ei_output="log", acquisition="ei")
        cfg.update(kw)
        m = ICEEModel(ModelConfig(**cfg)).eval()
    # a fresh head is near zero everywhere; scale the weights so scores are far from ties
    with torch.no_grad():
        for p in m.parameters():
            p.mul_(3.0)
    return m


def _mixed_set(n=300, seed=0):
    """Two continuous columns and a categorical one with 5 levels (codes 0..4 / 4)."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.random(n), rng.random(n), rng.integers(0, 5, n) / 4.0])
    return X, np.array([False, False, True])


def test_mismatch_counts_categorical_differences():
    gen = torch.Generator().manual_seed(0)
    xq = torch.randint(0, 3, (2, 7, 4), generator=gen).float()
    xk = torch.randint(0, 3, (2, 5, 4), generator=gen).float()
    cat = torch.tensor([[True, False, True, False], [False, False, False, False]])
    d = torch.tensor([4, 3])
    got = _mismatch(xq, xk, d, cat)[:, 0]
    want = torch.zeros(2, 7, 5)
    for i in range(7):
        for j in range(5):
            want[0, i, j] = sum(float(xq[0, i, c] != xk[0, j, c]) for c in (0, 2)) / 4
    assert torch.equal(got, want)
    assert _mismatch(xq, xk, d, None) is None


def test_overlap_kernel_in_the_prior():
    x = torch.tensor([[[0.0, 0.5], [0.0, 1.0], [1.0, 0.5]]], dtype=torch.float64)
    ls = torch.tensor([[0.5, 2.0]], dtype=torch.float64)
    cat = torch.tensor([[False, True]])
    K = kernel_matrix(x, x, ls, torch.tensor([1.0]), torch.tensor([0]), cat)[0]
    # rows 0 and 1 differ only in the categorical level: r^2 = 1 / 2^2; rows 0 and 2 in the continuous one
    assert K[0, 1].item() == pytest.approx(np.exp(-0.5 * 0.25))
    assert K[0, 2].item() == pytest.approx(np.exp(-0.5 * 4.0))
    # a categorical level's code value does not matter, only the match
    x2 = x.clone()
    x2[0, 1, 1] = 0.0
    assert kernel_matrix(x2, x2, ls, torch.tensor([1.0]), torch.tensor([0]), cat)[0, 0, 1].item() == pytest.approx(
        np.exp(-0.5 * 0.25))
    cfg = GPPriorConfig(d_min=3, d_max=3, pad_to=3, designs=("table",), categorical_prob=1.0)
    tb = sample_gp_tasks(cfg, 16, 64, torch.Generator().manual_seed(0))
    assert tb.cat is not None and bool(tb.cat.any())
    assert bool(tb.exact.all())  # an overlap-kernel GP keeps its exact posterior


def test_relabelling_categorical_levels_changes_no_score():
    m = _model()
    X, cat = _mixed_set()
    perm = np.array([3, 0, 4, 1, 2])  # level k -> level perm[k]
    X2 = X.copy()
    X2[:, 2] = perm[np.rint(X[:, 2] * 4).astype(int)] / 4.0
    idx = torch.tensor([[5, 17, 40, 99]])
    y = torch.tensor([[0.3, -1.0, 2.0, 0.1]])
    a = CandidateScorer(m, torch.tensor(X).float().unsqueeze(0), cat=torch.tensor(cat)).log_scores(idx, y)
    b = CandidateScorer(m, torch.tensor(X2).float().unsqueeze(0), cat=torch.tensor(cat)).log_scores(idx, y)
    assert torch.allclose(a, b, atol=1e-5)
    # without the flag the code is a coordinate and the relabelling does change scores
    c = CandidateScorer(m, torch.tensor(X).float().unsqueeze(0)).log_scores(idx, y)
    d = CandidateScorer(m, torch.tensor(X2).float().unsqueeze(0)).log_scores(idx, y)
    assert not torch.allclose(c, d, atol=1e-3)


def test_rank_features_make_decisions_invariant_to_increasing_transforms():
    m = _model(categorical=False, screen=False)
    X = np.random.default_rng(1).random((400, 2))
    f = lambda x: float(((x - 0.3) ** 2).sum())
    opt = Optimizer(m)
    base = opt.minimize(f, X, budget=25, seed=0).indices
    for g in (lambda v: np.log(v + 1e-3), lambda v: v ** 3 * 1e6, lambda v: np.exp(20 * v)):
        got = opt.minimize(lambda x: float(g(f(x))), X, budget=25, seed=0).indices
        assert np.array_equal(got, base)
    # the z-score model is not invariant (the property is the features', not the test's)
    z = Optimizer(_model(categorical=False, screen=False, value_features="z+rank"))
    zb = z.minimize(f, X, budget=25, seed=0).indices
    assert not all(np.array_equal(zb, z.minimize(lambda x: float(g(f(x))), X, budget=25, seed=0).indices)
                   for g in (lambda v: np.exp(20 * v), lambda v: v ** 3 * 1e6))


def test_campaign_encodes_strings_as_flagged_codes_for_a_categorical_model():
    pd = pytest.importorskip("pandas")
    rng = np.random.default_rng(0)
    n = 200
    df = pd.DataFrame({"lr": rng.random(n), "act": rng.choice(["relu", "tanh", "gelu"], n),
                       "opt": pd.Categorical(rng.choice(["s", "m", "l"], n), categories=["s", "m", "l"], ordered=True)})
    camp = Campaign(df, optimizer=Optimizer(_model()), seed=0)
    assert camp.X.shape == (n, 3) and camp.cat.tolist() == [False, True, False]
    assert sorted(set(camp.X[:, 1])) == [0.0, 1.0, 2.0]
    # the same set with the levels renamed (so they sort in another order) gives the same proposals
    ren = df.assign(act=df["act"].map({"relu": "z-relu", "tanh": "a-tanh", "gelu": "m-gelu"}))
    runs = []
    for frame in (df, ren):
        c = Campaign(frame, optimizer=Optimizer(_model()), seed=0)
        for _ in range(12):
            (i,) = c.ask()
            c.tell(i, float(frame["lr"].iat[i] + (frame["act"].iat[i] in ("tanh", "a-tanh"))))
        runs.append([h["index"] for h in c.history])
    assert runs[0] == runs[1]
    # a model without categorical inputs gets one-hot columns, as before
    assert Campaign(df, optimizer=Optimizer(_model(categorical=False, d_max=8)), seed=0).X.shape == (n, 1 + 3 + 3)


def test_campaign_categorical_numeric_columns_round_trip(tmp_path):
    X, _ = _mixed_set(120)
    X[:, 2] = np.rint(X[:, 2] * 4) * 10 + 7  # labels 7, 17, ... 47
    camp = Campaign(X, optimizer=Optimizer(_model()), seed=0, categorical=[2])
    assert camp.cat.tolist() == [False, False, True]
    for _ in range(3):
        (i,) = camp.ask()
        camp.tell(i, float(X[i, 0]))
    camp.save(tmp_path / "c.json")
    back = Campaign.load(tmp_path / "c.json", optimizer=Optimizer(_model()))
    assert back.cat.tolist() == [False, False, True] and np.array_equal(back.X, camp.X)
    with pytest.raises(InputError, match="not a column"):
        Campaign(X, optimizer=Optimizer(_model()), categorical=[5])


def test_cascade_with_a_long_shortlist_is_the_exact_path_and_a_short_one_stays_inside_it():
    m = _model()
    X, cat = _mixed_set(500)
    x = torch.tensor(X).float().unsqueeze(0)
    idx = torch.tensor([[1, 2, 3, 50, 60]])
    y = torch.tensor([[0.5, 0.1, 0.9, 0.3, -0.2]])
    exact = CandidateScorer(m, x, cat=torch.tensor(cat)).log_scores(idx, y)
    assert torch.equal(CandidateScorer(m, x, cat=torch.tensor(cat), shortlist=500).log_scores(idx, y), exact)
    sc = CandidateScorer(m, x, cat=torch.tensor(cat), shortlist=32)
    timings = {}
    s = sc.log_scores(idx, y, timings)
    assert set(timings) == {"encode", "screen", "candidates"}
    with torch.inference_mode():
        first = m.log_policy(m.score_screen(sc.c, sc.x, *m.encode_history(sc.x[:, idx[0]], y.double(),
                                                                         torch.ones_like(y, dtype=torch.bool), sc.d, sc.cat),
                                            sc.x[:, idx[0]], sc.d, sc.cat, y.double()), sc.acquisition)
    first = first.clone()  # a normal tensor, outside inference mode
    first[0, idx[0]] = -float("inf")
    short = torch.topk(first, 32, dim=1).indices[0]
    # shortlisted candidates carry the full model's score; every other one is >= 30 nats lower
    assert torch.allclose(s[0, short], exact[0, short], atol=1e-5)
    rest = torch.ones(500, dtype=torch.bool)
    rest[short] = False
    assert float(s[0, rest].max()) <= float(s[0, short].min()) - 30 + 1e-3
    excluded = torch.zeros(1, 500, dtype=torch.bool)
    excluded[0, idx[0]] = True
    g = int(choose(s, excluded, "greedy", None)[0, 0])
    assert g in short.tolist() and g == int(short[exact[0, short].argmax()])
    draws = choose(s, excluded, "sample", torch.Generator().manual_seed(0), q=20)[0].tolist()
    assert set(draws) <= set(short.tolist())


def test_shortlist_needs_a_first_stage():
    with pytest.raises(InputError, match="first-stage"):
        Optimizer(_model(screen=False), shortlist=64)
    with pytest.raises(InputError, match="shortlist"):
        Optimizer(_model(), shortlist=0)


def test_warm_start_reproduces_the_smaller_model_on_its_inputs():
    small = _model(d_max=3, categorical=False, screen=False, value_features="z+rank")
    big = ICEEModel(dataclasses.replace(small.cfg, d_max=6, categorical=True, screen=True)).eval()
    fresh = warm_start(big, small)
    assert all(n.startswith("screen.") for n in fresh) and fresh
    x = torch.rand(1, 90, 3, generator=torch.Generator().manual_seed(0))
    idx = torch.tensor([[4, 8, 15, 16]])
    y = torch.tensor([[0.2, 0.4, -0.3, 1.0]])
    a = CandidateScorer(small, x).log_scores(idx, y)
    b = CandidateScorer(big, x).log_scores(idx, y)
    assert torch.allclose(a, b, atol=1e-5)


def test_a_deeper_history_encoder_grows_from_a_shallower_one():
    small = _model(d_max=3, categorical=False, screen=False, value_features="z+rank")
    deep = ICEEModel(dataclasses.replace(small.cfg, history_layers=small.cfg.history_layers + 2)).eval()
    fresh = warm_start(deep, small)
    n = small.cfg.history_layers
    assert fresh and all(name.startswith((f"hist_blocks.{n}.", f"hist_blocks.{n + 1}.")) for name in fresh)
    x = torch.rand(1, 90, 3, generator=torch.Generator().manual_seed(1))
    idx, y = torch.tensor([[4, 8, 15, 16, 23]]), torch.tensor([[0.2, 0.4, -0.3, 1.0, 0.1]])
    a = CandidateScorer(small, x).log_scores(idx, y)
    b = CandidateScorer(deep, x).log_scores(idx, y)
    assert torch.allclose(a, b, atol=1e-5)  # the extra blocks start as the identity
    # ... and they can learn: their output projections get a gradient
    d = torch.tensor([3])
    memory, _ = deep.encode_history(x[:, idx[0]], y, torch.ones_like(y, dtype=torch.bool), d)
    memory.square().sum().backward()
    assert deep.hist_blocks[n].mlp.proj.weight.grad.abs().sum() > 0
    with pytest.raises(ConfigError, match="grow, not shrink"):
        warm_start(small, deep)


def test_first_stage_training_leaves_the_rest_frozen(tmp_path):
    from icee_bo.checkpoints import load_model, save_model
    from icee_bo.config import TrainConfig
    from icee_bo.errors import ConfigError
    from icee_bo.training import train

    base = _model(d_max=3)
    save_model(tmp_path / "base", base)
    common = dict(prior=GPPriorConfig(d_min=1, d_max=3, pad_to=3), model=base.cfg, steps=3, warmup=1, val_every=3,
                  val_tasks=4, val_n=24, val_budget=6, n_range=(24, 32), t_max=8, batch_size=4, prefixes=2, queries=8)
    with pytest.raises(ConfigError, match="train_only"):
        TrainConfig(**common, train_only="screen")  # no init_from
    with pytest.raises(ConfigError, match="distill"):
        TrainConfig(**common, screen_target="distill")  # not train_only
    cfg = TrainConfig(**common, init_from=str(tmp_path / "base"), train_only="screen", screen_target="distill",
                      val_shortlist=4)
    train(cfg, tmp_path / "run", progress=False)
    after = load_model(tmp_path / "run")
    a, b = base.state_dict(), after.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a if not k.startswith("screen."))
    assert any(not torch.equal(a[k], b[k]) for k in a if k.startswith("screen."))


def test_levels_design_puts_every_column_on_few_levels_and_flags_categoricals():
    cfg = GPPriorConfig(d_min=6, d_max=6, pad_to=8, designs=("levels",), categorical_prob=1.0)
    tb = sample_gp_tasks(cfg, 8, 256, torch.Generator().manual_seed(3))
    for b in range(8):
        for j in range(6):
            vals = torch.unique(tb.x[b, :, j])
            assert 2 <= len(vals) <= 8  # a grid of 2-8 levels, repeated across 256 rows
            assert torch.allclose(vals * (len(vals) - 1), torch.round(vals * (len(vals) - 1)), atol=1e-6)
        assert bool(tb.x[b, :, 6:].eq(0).all())  # the padding stays zero
    assert tb.cat is not None and bool(tb.cat[:, :6].all()) and not bool(tb.cat[:, 6:].any())
    assert bool(tb.exact.all())
    # with categorical_prob 0 the same design has ordinal levels only
    plain = sample_gp_tasks(GPPriorConfig(d_min=6, d_max=6, pad_to=8, designs=("levels",)), 8, 256,
                            torch.Generator().manual_seed(3))
    assert plain.cat is None
    # a mixture: some columns categorical, some not
    mixed = sample_gp_tasks(GPPriorConfig(d_min=6, d_max=6, pad_to=8, designs=("levels",), categorical_prob=0.5),
                            16, 128, torch.Generator().manual_seed(4))
    assert mixed.cat is not None and 0 < int(mixed.cat[:, :6].sum()) < 96


def test_the_default_on_a_five_level_categorical_set_decides_by_v18_invariantly_to_relabelling():
    X, cat = _mixed_set(n=240, seed=2)
    perm = np.array([3, 0, 4, 1, 2])
    X2 = X.copy()
    X2[:, 2] = perm[np.rint(X[:, 2] * 4).astype(int)] / 4.0
    f = lambda x: float((x[0] - 0.6) ** 2 + (x[1] - 0.2) ** 2) + [0.3, 0.0, 0.5, 0.1, 0.2][int(round(x[2] * 4))]
    g = lambda x: f(np.array([x[0], x[1], np.argsort(perm)[int(round(x[2] * 4))] / 4.0]))  # the same function, relabelled
    opt = Optimizer()
    assert opt.models[opt.route(X, cat)].cfg.categorical and opt.routes[opt.route(X, cat)].model == "v18"
    a = opt.minimize(f, X, budget=20, seed=0, categorical=[2]).indices
    b = opt.minimize(g, X2, budget=20, seed=0, categorical=[2]).indices
    assert np.array_equal(a, b)
    # read as coordinates (no flag: the v10 route for 3 columns) the relabelling does change the run
    c = opt.minimize(f, X, budget=20, seed=0).indices
    d = opt.minimize(g, X2, budget=20, seed=0).indices
    assert not np.array_equal(c, d)


def test_a_narrow_candidate_path_learns_a_teacher_on_its_frozen_encoder(tmp_path):
    """issue 20: a cheaper candidate path (candidate_width, fewer blocks) starts from a trained model's
    history encoder and learns that model's outputs; the encoder stays exactly as it was."""
    from icee_bo.checkpoints import load_model, save_model
    from icee_bo.config import TrainConfig
    from icee_bo.data import prior_batches
    from icee_bo.training import batch_loss, train

    base = _model(d_max=3, categorical=False, screen=False, candidate_layers=2, value_features="z+rank")
    save_model(tmp_path / "base", base)
    narrow = dataclasses.replace(base.cfg, candidate_width=8, candidate_layers=1)
    common = dict(prior=GPPriorConfig(d_min=1, d_max=3, pad_to=3), model=narrow, warmup=1, val_every=40,
                  val_tasks=4, val_n=24, val_budget=6, n_range=(24, 32), t_max=8, batch_size=4, prefixes=2, queries=8)
    with pytest.raises(ConfigError, match="init_from"):
        TrainConfig(**common, steps=2, train_only="candidates")
    with pytest.raises(ConfigError, match="teacher"):
        TrainConfig(**common, steps=2, init_from=str(tmp_path / "base"), teacher=str(tmp_path / "base"))
    with pytest.raises(ConfigError, match="candidate_width"):
        ModelConfig(width=32, heads=2, candidate_width=7)
    cfg = TrainConfig(**common, steps=80, lr=3e-3, init_from=str(tmp_path / "base"), train_only="candidates",
                      teacher=str(tmp_path / "base"))
    student = ICEEModel(narrow)
    fresh = warm_start(student, base)
    assert fresh and all(n.startswith(("cand_embed.", "cand_blocks.", "ln_out.", "head.")) for n in fresh)
    batch = prior_batches(cfg)(10_000)  # data no training step sees
    with torch.no_grad():
        before = float(batch_loss(student, batch, cfg, denom=8, teacher=base))
    train(cfg, tmp_path / "run", progress=False)
    after = load_model(tmp_path / "run").eval()
    assert after.cfg.cand_width == 8 and len(after.cand_blocks) == 1
    a, b = base.state_dict(), after.state_dict()
    encoder = [k for k in b if k.startswith(("hist_embed.", "hist_blocks.", "ln_mem.", "null"))]
    assert encoder and all(torch.equal(a[k], b[k]) for k in encoder)
    with torch.no_grad():
        assert float(batch_loss(after, batch, cfg, denom=8, teacher=base)) < 0.5 * before
    x = torch.rand(1, 40, 3, generator=torch.Generator().manual_seed(2))
    scores = CandidateScorer(after, x, acquisition="ei").log_scores(torch.tensor([[1, 5, 9]]), torch.tensor([[0.3, -0.2, 0.8]]))
    assert torch.isfinite(scores).all()


def test_top_weighted_distillation_counts_the_teachers_best_queries_more():
    from types import SimpleNamespace

    from icee_bo.training.objective import _distillation_loss

    teacher = torch.tensor([[[0.0, 0.0], [0.0, -5.0], [0.0, -5.0], [0.0, -5.0]]])  # query 0 is the teacher's best
    batch = SimpleNamespace(q_valid=torch.tensor([[True, True, True, True]]))
    wrong_at = lambda i: teacher + torch.nn.functional.one_hot(torch.tensor(i), 4).view(1, 4, 1).float()
    uniform = [float(_distillation_loss(wrong_at(i), teacher, batch, denom=1)) for i in (0, 3)]
    top = [float(_distillation_loss(wrong_at(i), teacher, batch, denom=1, top_weight=4.0)) for i in (0, 3)]
    assert uniform[0] == pytest.approx(uniform[1]) and top[0] > 3 * top[1]
    # the weights average to one over a row, so a student wrong everywhere by the same amount loses the same
    assert float(_distillation_loss(teacher + 1, teacher, batch, denom=1, top_weight=4.0)) == pytest.approx(
        float(_distillation_loss(teacher + 1, teacher, batch, denom=1)))
    with pytest.raises(ConfigError, match="teacher_top_weight"):
        from icee_bo.config import TrainConfig

        TrainConfig(teacher_top_weight=1.0)
