"""The predictive bar-distribution head (issue 18 item 2): one distribution, several acquisitions."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from icee_bo import Optimizer
from icee_bo import bar_distribution as bars
from icee_bo.checkpoints import load_model, save_model
from icee_bo.config import TrainConfig
from icee_bo.data import make_batch
from icee_bo.decision import CandidateScorer
from icee_bo.errors import ConfigError, InputError
from icee_bo.model import ICEEModel, ModelConfig
from icee_bo.priors import GPPriorConfig, exact_expected_improvement
from icee_bo.training.objective import batch_loss

BORDERS = bars.bar_borders(64)
TINY = dict(d_max=2, width=16, heads=2, history_layers=1, candidate_layers=1, value_features="robust+rank")


def _tiny(seed=0, **kw):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return ICEEModel(ModelConfig(**{**TINY, **kw})).eval()


def test_borders_put_zero_on_a_border_and_are_finest_near_it():
    b = BORDERS
    assert len(b) == 65 and float(b[0]) == -bars.NEG_RANGE and float(b[-1]) == bars.POS_RANGE
    assert bool((b[1:] > b[:-1]).all()) and (b == 0).sum() == 1
    width = b[1:] - b[:-1]
    k = int((b < 0).sum())
    assert float(width[k - 1]) < float(width[0]) / 5 and float(width[k]) < float(width[-1]) / 5


def test_a_binned_normal_gives_back_its_pi_ei_and_quantile():
    mean = torch.tensor([0.5, -0.3, 2.0, 0.0, 6.0], dtype=torch.float64)
    sd = torch.tensor([0.4, 0.2, 1.0, 1.0, 2.0], dtype=torch.float64)
    p = bars.bin_probabilities(mean, sd, BORDERS)
    assert torch.allclose(p.sum(-1), torch.ones(5, dtype=torch.float64))
    logits = torch.log(p.clamp_min(1e-38)).float()
    pi, ei = exact_expected_improvement(mean, sd.square(), torch.zeros((), dtype=torch.float64))
    # 0 is a border, so PI is exact; EI uses bin midpoints; the quantile interpolates within a bin
    assert torch.allclose(bars.log_probability_of_improvement(logits, BORDERS).exp().double(), pi, rtol=1e-4)
    assert torch.allclose(bars.log_expected_improvement(logits, BORDERS).exp().double(), ei, rtol=0.05)
    z10 = -1.2815516
    assert torch.allclose(bars.quantile(logits, BORDERS, 0.1).double(), mean + z10 * sd, atol=0.05)


def test_a_sampled_value_is_one_bin_and_values_beyond_the_range_go_to_the_outer_bins():
    p = bars.bin_probabilities(torch.tensor([0.05, -0.05, -100.0, 1e6]), torch.zeros(4), BORDERS)
    k = int((BORDERS < 0).sum())
    assert torch.equal(p.argmax(-1), torch.tensor([k, k - 1, 0, 63])) and torch.equal(p.max(-1).values, torch.ones(4, dtype=torch.float64))


def test_the_cross_entropy_is_minimised_by_the_target_itself():
    target = bars.bin_probabilities(torch.tensor([0.3]), torch.tensor([0.7]), BORDERS).float()
    logits = torch.log(target.clamp_min(1e-30)).requires_grad_(True)
    bars.cross_entropy(logits, target).sum().backward()
    assert float(logits.grad.abs().max()) < 1e-5  # softmax(logits) - target
    other = torch.zeros(1, 64)
    assert float(bars.cross_entropy(other, target)) > float(bars.cross_entropy(logits.detach(), target)) + 0.5


def test_predictive_targets_agree_with_the_pi_labels():
    cfg = TrainConfig(prior=GPPriorConfig(d_min=1, d_max=2, pad_to=2, noise_prob=0.5), model=ModelConfig(**TINY, predictive_bars=16),
                      targets="exact", batch_size=6, queries=32, n_range=(64, 80), t_max=12)
    b = make_batch(cfg, 3)
    assert b.exact.all() and bool((b.pred_std > 0).all())
    # the exact PI label is P(u < 0) of the normal target in incumbent-relative units
    pi = 0.5 * torch.erfc(b.pred_mean / (math.sqrt(2) * b.pred_std))
    assert torch.allclose(pi[b.q_valid], b.target[b.q_valid], atol=1e-4)
    sampled = make_batch(dataclasses.replace(cfg, targets="sampled"), 3)
    assert bool((sampled.pred_std == 0).all())
    assert torch.equal((sampled.pred_mean < 0).float()[sampled.q_valid], sampled.target[sampled.q_valid])


def test_the_loss_trains_the_bar_head_and_only_the_full_model_has_it():
    cfg = TrainConfig(prior=GPPriorConfig(d_min=1, d_max=2, pad_to=2), model=ModelConfig(**TINY, predictive_bars=16, ei_head=True,
                                                                              ei_output="log", screen=True),
                      targets="exact", batch_size=4, queries=16, n_range=(40, 48), t_max=8, pred_weight=2.0)
    torch.manual_seed(0)
    model = ICEEModel(cfg.model)
    b = make_batch(cfg, 0)
    out = model(b)
    assert out.full.shape[-1] == 18 and out.first_stage.shape[-1] == 2
    loss = batch_loss(model, b, cfg, 16)
    loss.backward()
    assert float(model.bar_head.weight.grad.abs().sum()) > 0
    without = batch_loss(model, b, dataclasses.replace(cfg, pred_weight=0.0), 16)
    target = bars.bin_probabilities(b.pred_mean, b.pred_std, model.bar_borders)
    ce = (bars.cross_entropy(out.full[..., 2:], target) * b.q_valid).sum() / (16 * b.q_valid.shape[1])
    assert torch.allclose(loss - without, 2.0 * ce, rtol=1e-4)


def test_acquisitions_of_a_predictive_model_and_bad_uses():
    m = _tiny(predictive_bars=32)
    assert m.cfg.acquisitions == ("pi", "pred-pi", "pred-ei", "pred-ucb")
    assert _tiny().cfg.acquisitions == ("pi",)
    for bad in (1, -2):
        with pytest.raises(ConfigError, match="predictive_bars"):
            ModelConfig(**TINY, predictive_bars=bad)
    with pytest.raises(ConfigError, match="no predictive head"):
        _tiny().log_policy(torch.zeros(3, 2), "pred-pi")
    with pytest.raises(ConfigError, match="full model's outputs"):
        m.log_policy(torch.zeros(3, 2), "pred-ei")  # a first stage's outputs have no bars
    with pytest.raises(InputError, match="not a log-probability"):
        Optimizer(model=m, acquisition="pred-ucb", mode="sample")


@pytest.mark.parametrize("acquisition", ["pred-pi", "pred-ei", "pred-ucb"])
def test_predictive_decisions_are_affine_invariant_and_differ_from_the_policy_head(acquisition):
    m = _tiny(predictive_bars=32)
    X = np.random.default_rng(0).random((200, 2))
    f = lambda x: float(np.sin(4 * x[0]) * x[1] + x[0] ** 2)
    opt = Optimizer(model=m, acquisition=acquisition)
    base = opt.minimize(f, X, budget=10, seed=0).indices.tolist()
    assert base == opt.minimize(lambda x: 1e5 * f(x) - 7.0, X, budget=10, seed=0).indices.tolist()
    assert base != Optimizer(model=m, acquisition="pi").minimize(f, X, budget=10, seed=0).indices.tolist()


def test_a_checkpoint_keeps_the_bar_head_and_the_cascade_shortlists_by_the_policy_head(tmp_path):
    m = _tiny(predictive_bars=16, screen=True)
    save_model(tmp_path / "m", m)
    back = load_model(tmp_path / "m")
    x = torch.rand(1, 300, 2, generator=torch.Generator().manual_seed(0))
    idx, y = torch.tensor([[1, 7, 30]]), torch.tensor([[0.3, -0.1, 0.9]])
    exact = CandidateScorer(m, x, acquisition="pred-ei").log_scores(idx, y)
    assert torch.equal(CandidateScorer(back, x, acquisition="pred-ei").log_scores(idx, y), exact)
    cascade = CandidateScorer(back, x, acquisition="pred-ei", shortlist=40).log_scores(idx, y)
    top = torch.topk(cascade, 40).indices
    assert torch.equal(cascade[0, top[0]], exact[0, top[0]])  # the shortlist gets the full model's scores
