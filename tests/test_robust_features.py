"""The robust value feature (``value_features="robust+rank"``, issue 18 item 3)."""

import math

import numpy as np
import torch

from icee_bo.model import ICEEModel, ModelConfig
from icee_bo.value_features import ROBUST_CLIP, history_features, robust_z
from icee_bo.warm_start import warm_start


def _valid(y):
    return torch.ones(y.shape, dtype=torch.bool)


def test_robust_z_is_unchanged_by_positive_affine_maps_and_matches_a_normal_scale():
    rng = np.random.default_rng(0)
    y = torch.as_tensor(rng.standard_normal((3, 400)))
    r = robust_z(y, _valid(y))
    assert torch.allclose(robust_z(1e6 * y - 42.0, _valid(y)), r, atol=1e-9)
    # on normal data median/MAD estimate mean/sd: asinh of a standard normal's quantiles
    z = (y - y.median(1, keepdim=True).values) / y.std(1, keepdim=True)
    assert float((torch.sinh(r) - z).abs().median()) < 0.1


def test_one_huge_penalty_keeps_the_ordinary_values_apart():
    y = torch.tensor([[0.1, 0.2, 0.3, 1e300]], dtype=torch.float64)
    r = robust_z(y, _valid(y))[0]
    assert r[0] < r[1] < r[2]  # the z-score maps these three to one float
    assert float(r[1] - r[0]) > 0.3 and float(r[2] - r[1]) > 0.3
    assert float(r[3]) == ROBUST_CLIP
    f = history_features(y, _valid(y), "robust+rank")[0]
    assert bool(torch.isfinite(f).all()) and f[0, 2] == 1.0 and f[1:, 2].sum() == 0  # only 0.1 is best


def test_ties_and_padding():
    # more than half the values tie: MAD is 0, the mean absolute deviation scales instead
    y = torch.tensor([[5.0, 5.0, 5.0, 1.0, 9.0], [2.0, 2.0, 2.0, 2.0, 2.0]], dtype=torch.float64)
    r = robust_z(y, _valid(y))
    assert torch.isfinite(r).all() and r[0, 3] < 0 < r[0, 4] and float(r[0, :3].abs().max()) == 0.0
    assert float(r[1].abs().max()) == 0.0  # a constant row
    valid = torch.tensor([[True, True, True, False, False]])
    padded = robust_z(torch.tensor([[1.0, 2.0, 4.0, math.inf, -1e308]], dtype=torch.float64), valid)
    assert torch.equal(padded[0, :3], robust_z(torch.tensor([[1.0, 2.0, 4.0]], dtype=torch.float64), valid[:, :3])[0])
    assert float(padded[0, 3:].abs().max()) == 0.0


def test_a_robust_model_warm_starts_from_a_z_rank_model():
    torch.manual_seed(0)
    base = dict(d_max=2, width=16, heads=2, history_layers=1, candidate_layers=1)
    old = ICEEModel(ModelConfig(**base, value_features="z+rank"))
    new = ICEEModel(ModelConfig(**base, value_features="robust+rank"))
    warm_start(new, old)
    assert torch.equal(new.hist_embed[0].weight, old.hist_embed[0].weight)
