"""Exact-posterior targets, the EI head, rank features and the oracle baselines (issues 9 and 10)."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from icee_bo import Optimizer
from icee_bo.baselines.oracle import OracleGP
from icee_bo.benchmarks import build_tasks, make_task
from icee_bo.config import TrainConfig
from icee_bo.data import make_batch
from icee_bo.labels import improvement_targets
from icee_bo.model import ICEEModel, ModelConfig, history_features
from icee_bo.priors import (GPPriorConfig, exact_expected_improvement, exact_probability_of_improvement,
                            posterior_predictive, sample_gp_tasks)


def test_exact_pi_and_ei_match_monte_carlo():
    gen = torch.Generator().manual_seed(0)
    mean, sd, inc = torch.tensor([[0.3, -0.2, 1.0]]), torch.tensor([[0.5, 1.2, 0.1]]), torch.tensor([0.1])
    pi, ei = exact_expected_improvement(mean.double(), sd.double().square(), inc)
    draws = mean + sd * torch.randn(200_000, 3, generator=gen)
    assert torch.allclose(pi[0].float(), (draws < inc).float().mean(0), atol=5e-3)
    assert torch.allclose(ei[0].float(), (inc - draws).clamp_min(0).mean(0), atol=5e-3)


def test_posterior_ignores_padded_history_entries():
    gen = torch.Generator().manual_seed(1)
    xh, yh, xq = torch.rand(1, 5, 2, generator=gen), torch.randn(1, 5, generator=gen), torch.rand(1, 7, 2, generator=gen)
    args = (torch.tensor([[0.3, 0.5]]), torch.tensor([1.2]), torch.tensor([1]), torch.tensor([0.05]))
    m1, v1 = posterior_predictive(xh, yh, torch.ones(1, 5, dtype=torch.bool), xq, *args)
    xh2 = torch.cat([xh, torch.rand(1, 3, 2, generator=gen)], 1)
    yh2 = torch.cat([yh, 100 * torch.randn(1, 3, generator=gen)], 1)
    m2, v2 = posterior_predictive(xh2, yh2, torch.tensor([[True] * 5 + [False] * 3]), xq, *args)
    assert torch.allclose(m1, m2, atol=1e-8) and torch.allclose(v1, v2, atol=1e-8)


def test_exact_targets_have_the_expectation_of_the_sampled_labels():
    base = TrainConfig(prior=GPPriorConfig(d_min=1, d_max=3, noise_prob=0.0), model=ModelConfig(ei_head=True),
                       batch_size=16, queries=64, n_range=(128, 160), t_max=20)
    ex = dataclasses.replace(base, targets="exact")
    s = [make_batch(base, k) for k in range(12)]
    e = [make_batch(ex, k) for k in range(12)]  # the same tasks, histories and queries
    pi_s = torch.cat([b.target[b.q_valid] for b in s]).mean()
    pi_e = torch.cat([b.target[b.q_valid] for b in e]).mean()
    assert abs(float(pi_s - pi_e)) < 0.02 and all(b.exact.all() for b in e)
    var_s = torch.cat([b.target[b.q_valid] for b in s]).var()
    var_e = torch.cat([b.target[b.q_valid] for b in e]).var()
    assert var_e < var_s  # Rao-Blackwellised: same mean, less variance


@pytest.mark.parametrize("warp", [dict(warp_prob=1.0), dict(tail_warp_prob=1.0), dict(warp_prob=1.0, tail_warp_prob=1.0)],
                         ids=["kumaraswamy", "tail", "both"])
def test_warped_tasks_keep_exact_pi_labels_and_sample_the_rest(warp):
    # an increasing warp keeps which values improve: the PI label is the unwarped GP's exact PI (so it is
    # the sampled labels' expectation), while EI and the predictive labels fall back to the sampled ones
    prior = GPPriorConfig(d_min=1, d_max=3, noise_prob=0.3, **warp)
    base = TrainConfig(prior=prior, model=ModelConfig(ei_head=True), batch_size=16, queries=64,
                       n_range=(128, 160), t_max=20)
    ex = dataclasses.replace(base, targets="exact")
    s = [make_batch(base, k) for k in range(12)]
    e = [make_batch(ex, k) for k in range(12)]
    assert not any(b.exact.any() for b in e)
    assert all(torch.equal(bs.improvement, be.improvement) for bs, be in zip(s, e))
    pi = torch.cat([b.target[b.q_valid] for b in e])
    assert ((pi > 0.01) & (pi < 0.99)).float().mean() > 0.2  # graded, not 0/1 labels
    diff = torch.cat([torch.where(bs.q_valid, bs.target - be.target, 0.0).sum(1) / bs.q_valid.sum(1)
                      for bs, be in zip(s, e)])
    assert abs(float(diff.mean())) < 4 * float(diff.std()) / math.sqrt(len(diff))
    assert float(diff.abs().mean()) > 0.0  # the labels did change


def test_tail_warp_keeps_the_order_and_makes_heavy_tails_either_way():
    gen = torch.Generator().manual_seed(5)
    plain = sample_gp_tasks(GPPriorConfig(d_min=2, d_max=2), 64, 256, torch.Generator().manual_seed(5))
    tail = sample_gp_tasks(GPPriorConfig(d_min=2, d_max=2, tail_warp_prob=1.0), 64, 256, gen)
    assert torch.equal(plain.x, tail.x) and not tail.exact.any() and tail.pi_exact.all()
    assert torch.equal(tail.y_unwarped, plain.y)
    order = plain.y.argsort(1)
    # increasing, row by row (up to float32 rounding: values that tie in float32 may differ in float64)
    assert (tail.y.gather(1, order).diff(dim=1) >= -1e-6 * tail.y.abs().amax(1, keepdim=True)).all()
    z = (tail.y - tail.y.mean(1, keepdim=True)) / tail.y.std(1, keepdim=True)
    skew = z.pow(3).mean(1)
    assert (skew > 1.0).float().mean() > 0.2 and (skew < -1.0).float().mean() > 0.2  # wells and decades
    assert z.min(1).values.min() < -6  # a narrow well far below the rest, as no Gaussian draw of 256 has
    zp = (plain.y - plain.y.mean(1, keepdim=True)) / plain.y.std(1, keepdim=True)
    assert zp.pow(3).mean(1).abs().max() < 1.0 and zp.min() > -5  # the unwarped draws have neither


def test_rank_feature_is_invariant_to_increasing_maps():
    y = torch.tensor([[0.3, -1.2, 2.5, 0.31, 7.0]], dtype=torch.float64)
    valid = torch.ones_like(y, dtype=torch.bool)
    a = history_features(y, valid, "z+rank")[..., 4]
    b = history_features(torch.exp(3 * y), valid, "z+rank")[..., 4]
    assert torch.equal(a, b) and a[0, 1] < a[0, 0] < a[0, 3] < a[0, 2] < a[0, 4]


def test_ei_head_models_are_affine_invariant_and_rank_by_their_head():
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1, ei_head=True,
                                      ei_output="log", value_features="z+rank", acquisition="ei")).eval()
    X = np.random.default_rng(0).random((300, 2))
    f = lambda x: float(np.sin(4 * x[0]) * x[1])
    opt = Optimizer(model=model)
    assert opt.acquisition == "ei"
    base = opt.minimize(f, X, budget=12, seed=0)
    assert base.indices.tolist() == opt.minimize(lambda x: 1e6 * f(x) - 3e7, X, budget=12, seed=0).indices.tolist()
    assert base.indices.tolist() != Optimizer(model=model, acquisition="pi").minimize(f, X, budget=12, seed=0).indices.tolist()


def test_oracle_pi_is_the_exact_pi_and_beats_random():
    task = make_task(build_tasks("gp-prior", dims=(2,), n=256, count=1)[0])
    h = task.hyper
    idx = np.array([3, 40, 100])
    y = task.values[idx]
    pi = exact_probability_of_improvement(torch.as_tensor(h.x[idx]), torch.as_tensor(y), torch.as_tensor(h.x),
                                          torch.as_tensor(h.lengthscale), h.outputscale, h.kernel, h.noise_std)
    free = np.setdiff1d(np.arange(256), idx)
    from icee_bo.core.proposer import History

    oracle = OracleGP(h, "pi")
    got = oracle.propose(oracle.prepare(task.X), History.of(idx, y, 256), 1, np.random.default_rng(0))[0]
    assert got == free[int(pi[free].argmax())]
    for rule, q in (("ei", 0.02), ("ucb", 0.02), ("ts", 0.1)):  # Thompson sampling explores more
        res = OracleGP(h, rule).minimize(lambda i: float(task.values[i]), task.X, budget=20, seed=0, by_index=True)
        assert res.best_y <= np.quantile(task.values, q), rule


@pytest.mark.parametrize("prior", [
    GPPriorConfig(d_min=1, d_max=3, noise_prob=0.0, bowl_prob=1.0, bowl_amplitude=(2.0, 8.0)),
    GPPriorConfig(d_min=2, d_max=4, noise_prob=0.3, kernels=("rbf-additive", "matern52-additive"), irrelevant_prob=0.3),
], ids=["bowl", "additive"])
def test_exact_targets_of_bowls_and_additive_kernels_are_the_sampled_labels_expectations(prior):
    # a known quadratic prior mean, or an additive kernel: the exact PI and EI must still be the
    # expectations of the sampled labels
    base = TrainConfig(prior=prior, model=ModelConfig(ei_head=True), batch_size=16, queries=64,
                       n_range=(128, 160), t_max=20)
    ex = dataclasses.replace(base, targets="exact")
    s = [make_batch(base, k) for k in range(12)]
    e = [make_batch(ex, k) for k in range(12)]
    assert all(b.exact.all() for b in e)
    for field in ("target", "improvement"):
        # the same queries: a paired z-test of the sampled minus the exact label, one mean per history
        # (the queries of one history are correlated)
        diff = torch.cat([torch.where(bs.q_valid, getattr(bs, field) - getattr(be, field), 0.0).sum(1)
                          / bs.q_valid.sum(1) for bs, be in zip(s, e)])
        assert abs(float(diff.mean())) < 4 * float(diff.std()) / math.sqrt(len(diff)), field


def test_bowl_prior_adds_a_known_mean_and_leaves_other_streams_unchanged():
    gen = lambda: torch.Generator().manual_seed(3)
    plain = sample_gp_tasks(GPPriorConfig(), 4, 64, gen())
    assert plain.mean is None
    bowl = sample_gp_tasks(GPPriorConfig(bowl_prob=1.0), 4, 64, gen())
    assert torch.equal(plain.x, bowl.x)  # the bowl's draws come after the function's
    assert torch.allclose(bowl.f.double() - bowl.mean, plain.f.double(), atol=1e-5)
    assert (bowl.mean >= 0).all() and (bowl.mean.std(1) > 0).all()


def test_bowl_centre_range_moves_the_bowls_minima_inside_and_keeps_the_default_stream():
    gen = lambda: torch.Generator().manual_seed(4)
    base = dict(d_min=4, d_max=4, bowl_prob=1.0)
    old = sample_gp_tasks(GPPriorConfig(**base), 128, 256, gen())
    same = sample_gp_tasks(GPPriorConfig(**base, bowl_centre_range=(-0.5, 1.5)), 128, 256, gen())
    inside = sample_gp_tasks(GPPriorConfig(**base, bowl_centre_range=(0.0, 1.0)), 128, 256, gen())
    assert torch.equal(old.mean, same.mean) and torch.equal(old.f, same.f)

    def face_distance(tb):  # of each bowl's lowest candidate: its distance to the cube's nearest face
        x = tb.x[torch.arange(128), tb.mean.argmin(1), :4]
        return torch.minimum(x, 1 - x).amin(1)

    assert float(face_distance(inside).mean()) > 2 * float(face_distance(old).mean())
    with pytest.raises(Exception, match="bowl_centre_range"):
        GPPriorConfig(bowl_centre_range=(1.0, 0.0))


def test_bowl_basins_add_local_minima_below_the_single_bowl_and_keep_its_stream():
    gen = lambda: torch.Generator().manual_seed(5)
    base = dict(d_min=1, d_max=1, pad_to=1, bowl_prob=1.0, bowl_centre_range=(0.1, 0.9), designs=("uniform",))
    one = sample_gp_tasks(GPPriorConfig(**base), 64, 200, gen())
    same = sample_gp_tasks(GPPriorConfig(**base, bowl_basins=(1, 1)), 64, 200, gen())
    three = sample_gp_tasks(GPPriorConfig(**base, bowl_basins=(3, 3)), 64, 200, gen())
    assert torch.equal(one.mean, same.mean) and torch.equal(one.f, same.f)
    assert torch.equal(one.x, three.x)
    # the first basin is the single bowl, so the lowest of three is nowhere above it, and the GP draw is the same
    assert (three.mean <= one.mean + 1e-12).all()
    assert torch.allclose(three.f.double() - three.mean, one.f.double() - one.mean, atol=1e-5)

    def local_minima(tb):  # of the mean along the sorted 1-D grid, per task
        order = tb.x[..., 0].argsort(1)
        m = tb.mean.gather(1, order)
        inner = (m[:, 1:-1] < m[:, :-2]) & (m[:, 1:-1] < m[:, 2:])
        return inner.sum(1) + (m[:, 0] < m[:, 1]) + (m[:, -1] < m[:, -2])

    assert (local_minima(one) == 1).all()
    assert float((local_minima(three) >= 2).float().mean()) > 0.5
    with pytest.raises(Exception, match="bowl_basins"):
        GPPriorConfig(bowl_basins=(2, 1))
    with pytest.raises(Exception, match="bowl_basins"):
        GPPriorConfig(bowl_basins=(0, 2))


def test_latent_targets_label_noisy_tasks_by_the_plug_in_incumbent_and_leave_noise_free_ones_alone():
    from icee_bo.data import _dense_labels
    from icee_bo.priors import TaskBatch

    # two 1-D tasks on the same 8 points, one noise-free and one noisy; the history is the first 4 points
    x = torch.linspace(0, 1, 8).view(1, 8, 1).expand(2, 8, 1).float()
    f = torch.sin(6 * x[..., 0])
    y = f + torch.tensor([[0.0], [1.0]]) * torch.tensor([0.3, -0.4, 0.2, -0.5, 0.1, 0.0, -0.2, 0.3])
    noise = torch.tensor([0.0, 0.4], dtype=torch.float64)
    tasks = TaskBatch(x=x, f=f, y=y, d=torch.tensor([1, 1]), lengthscale=torch.full((2, 1), 0.3, dtype=torch.float64),
                      outputscale=torch.ones(2, dtype=torch.float64), noise_std=noise, kernel=torch.zeros(2, dtype=torch.long),
                      exact=torch.tensor([True, True]))
    hist, qi = torch.arange(4).view(1, 1, 4).expand(2, 1, 4), torch.arange(4, 8).view(1, 1, 4).expand(2, 1, 4)
    xh, xq, yh = x[:, :4], x[:, 4:], y[:, :4]
    valid, inc = torch.ones(2, 4, dtype=torch.bool), yh.min(-1).values
    observed = _dense_labels(tasks, qi, hist, xq, xh, yh, valid, inc, exact=True)
    latent = _dense_labels(tasks, qi, hist, xq, xh, yh, valid, inc, exact=True, latent=True)
    assert torch.equal(observed[0][0], latent[0][0]) and torch.equal(observed[1][0], latent[1][0])  # noise-free
    assert all(torch.equal(a, b) for a, b in zip(observed[3:], latent[3:]))  # exact flags, predictive targets
    # the noisy task: P(f(a) < min_j E[f(x_j) | H]) from the posterior of f, by hand
    args = (tasks.lengthscale[1:], tasks.outputscale[1:], tasks.kernel[1:], noise[1:])
    mu_h, _ = posterior_predictive(xh[1:], yh[1:], valid[1:], xh[1:], *args)
    mu_q, var_q = posterior_predictive(xh[1:], yh[1:], valid[1:], xq[1:], *args)
    z = (mu_h.min() - mu_q) / (var_q - 0.4**2).sqrt()
    assert torch.allclose(latent[0][1].double(), 0.5 * torch.erfc(-z[0] / math.sqrt(2)), atol=1e-6)
    assert not torch.allclose(latent[0][1], observed[0][1], atol=1e-3)


def test_quantized_tasks_tie_on_plateaus_keep_the_order_and_take_sampled_labels():
    gen = lambda: torch.Generator().manual_seed(6)
    base = dict(d_min=2, d_max=2, pad_to=2, noise_prob=0.0)
    plain = sample_gp_tasks(GPPriorConfig(**base), 32, 150, gen())
    q = sample_gp_tasks(GPPriorConfig(**base, quantize_prob=1.0, quantize_levels=(4, 12)), 32, 150, gen())
    assert torch.equal(plain.x, q.x)  # the quantisation draws come after every other draw
    for b in range(32):
        levels = torch.unique(q.y[b])
        assert 2 <= len(levels) <= 13 and len(torch.unique(plain.y[b])) == 150  # a GP draw never ties; these do
        order = plain.y[b].argsort()
        assert bool((q.y[b][order].diff() >= 0).all())  # rounding down keeps the order where it does not tie
        assert bool((q.y[b] <= plain.y[b] + 1e-6).all())
    assert not bool(q.exact.any()) and not bool(q.pi_exact.any()) and bool(plain.exact.all())
    # the labels: a tie with the incumbent is no improvement
    cfg = TrainConfig(prior=GPPriorConfig(**{**base, "pad_to": 8}, quantize_prob=1.0, quantize_levels=(4, 4)),
                      model=ModelConfig(ei_head=True), batch_size=4, queries=32, n_range=(150, 150), t_max=20,
                      targets="exact")
    batch = make_batch(cfg, 0)
    assert not bool(batch.exact.any())  # sampled labels: 0 or 1, not a posterior probability
    assert bool(make_batch(dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, quantize_prob=0.0)), 0).exact.all())
    assert set(batch.target.unique().tolist()) <= {0.0, 1.0} and 0 < float(batch.target.mean()) < 1
    assert improvement_targets(torch.tensor([[0.5, 0.25, 0.75]]).double(), torch.tensor([0.5]).double()).tolist() \
        == [[0.0, 1.0, 0.0]]  # a tie with the incumbent is no improvement
    with pytest.raises(Exception, match="quantize_levels"):
        GPPriorConfig(quantize_levels=(1, 4))
    with pytest.raises(Exception, match="quantize_prob"):
        GPPriorConfig(quantize_prob=1.5)
