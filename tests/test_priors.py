import dataclasses
import math

import torch

from icee_bo.priors import GPPriorConfig, kernel_matrix, robust_cholesky, sample_gp_tasks


def test_empirical_covariance_matches_kernel():
    # fixed candidates and hyperparameters; many independent draws of f
    gen = torch.Generator().manual_seed(0)
    B, N, D = 4000, 12, 2
    x = torch.rand(1, N, D, generator=gen, dtype=torch.float64).expand(B, N, D)
    ls = torch.tensor([[0.3, 0.6]], dtype=torch.float64).expand(B, D)
    for kernel in (0, 1):
        K = kernel_matrix(x[:1], x[:1], ls[:1], torch.tensor([1.5]), torch.tensor([kernel]))[0]
        L = robust_cholesky(K.unsqueeze(0).expand(B, N, N).clone())
        f = (L @ torch.randn(B, N, 1, generator=gen, dtype=torch.float64)).squeeze(-1)
        emp = f.T @ f / B
        assert torch.allclose(emp, K, atol=0.12), (emp - K).abs().max()


def test_sampler_covariance_through_public_api():
    # the whole sampler: with d fixed and one lengthscale value, the per-pair covariance
    # of f across tasks must match the kernel of each task's own inputs on average
    cfg = GPPriorConfig(d_min=1, d_max=1, pad_to=1, kernels=("rbf",), lengthscale_range=(0.4, 0.4),
                        lengthscale_spread=1.0, outputscale_range=(1.0, 1.0), designs=("uniform",))
    tb = sample_gp_tasks(cfg, 3000, 2, torch.Generator().manual_seed(1))
    r = (tb.x[:, 0, 0] - tb.x[:, 1, 0]).double()
    k = torch.exp(-0.5 * r.square() / 0.4**2)
    prod = tb.f[:, 0].double() * tb.f[:, 1].double()
    # E[f0 f1 - k] = 0 and E[f0^2] = 1
    assert abs(float((prod - k).mean())) < 0.06
    assert abs(float(tb.f[:, 0].double().square().mean()) - 1.0) < 0.08


def test_ill_conditioned_kernel_never_crashes():
    x = torch.zeros(2, 50, 3, dtype=torch.float64)  # identical points: rank one
    x[1] = torch.linspace(0, 1e-6, 50).view(50, 1).expand(50, 3)
    K = kernel_matrix(x, x, torch.full((2, 3), 10.0, dtype=torch.float64), torch.ones(2), torch.zeros(2, dtype=torch.long))
    L = robust_cholesky(K)
    assert torch.isfinite(L).all()
    assert torch.allclose(L @ L.transpose(1, 2), K, atol=1e-2)


def test_seeded_and_padded():
    cfg = GPPriorConfig()
    a = sample_gp_tasks(cfg, 8, 64, torch.Generator().manual_seed(5))
    b = sample_gp_tasks(cfg, 8, 64, torch.Generator().manual_seed(5))
    assert torch.equal(a.f, b.f) and torch.equal(a.x, b.x)
    for i in range(8):
        d = int(a.d[i])
        assert torch.all(a.x[i, :, d:] == 0)
        assert math.isinf(float(a.lengthscale[i, -1])) or d == cfg.pad_to
    assert torch.equal(a.y, a.f) or cfg.noise_prob > 0


def test_output_warp_is_monotone_and_optional():
    base = GPPriorConfig(d_min=2, d_max=2, noise_prob=0.5)
    warped = GPPriorConfig(d_min=2, d_max=2, noise_prob=0.5, warp_prob=1.0)
    a = sample_gp_tasks(base, 6, 100, torch.Generator().manual_seed(3))
    b = sample_gp_tasks(warped, 6, 100, torch.Generator().manual_seed(3))
    assert torch.equal(a.x, b.x)
    for i in range(6):  # same ordering of the values, different values
        assert torch.equal(torch.argsort(a.f[i]), torch.argsort(b.f[i]))
        assert torch.equal(torch.argsort(a.y[i]), torch.argsort(b.y[i]))
    assert not torch.allclose(a.f, b.f)
    assert float(b.f.min()) >= 0.0 and float(b.f.max()) <= 1.0


def test_additive_kernels_average_one_dimensional_ones_over_active_dimensions():
    gen = torch.Generator().manual_seed(2)
    x1, x2 = torch.rand(2, 5, 4, generator=gen, dtype=torch.float64), torch.rand(2, 6, 4, generator=gen, dtype=torch.float64)
    x1[..., 3] = x2[..., 3] = 0.0  # a padded dimension
    ls = torch.tensor([[0.3, 0.5, 0.8, 1.0]] * 2, dtype=torch.float64)
    active = torch.tensor([[True, True, True, False]] * 2)
    K = kernel_matrix(x1, x2, ls, torch.tensor([2.0, 2.0]), torch.tensor([2, 3]), None, active)
    one_d = [kernel_matrix(x1[..., j:j + 1], x2[..., j:j + 1], ls[:, j:j + 1], torch.tensor([2.0, 2.0]),
                           torch.tensor([0, 1])) for j in range(3)]
    assert torch.allclose(K, sum(one_d) / 3, atol=1e-12)


def test_additive_draws_have_no_interactions():
    # f(a, b) + f(a', b') - f(a, b') - f(a', b) = 0 for a sum of one-coordinate functions
    cfg = GPPriorConfig(d_min=2, d_max=2, pad_to=2, kernels=("rbf-additive", "matern52-additive"), designs=("grid",))
    tb = sample_gp_tasks(cfg, 6, 64, torch.Generator().manual_seed(4))
    joint = sample_gp_tasks(dataclasses.replace(cfg, kernels=("rbf", "matern52")), 6, 64, torch.Generator().manual_seed(4))
    def contrast(t):
        out = []
        for b in range(6):
            f = {tuple(r): v for r, v in zip(t.x[b].tolist(), t.f[b].tolist())}
            keys = list(f)
            for (a, c), (a2, c2) in zip(keys[:-1:2], keys[1::2]):
                if (a, c2) in f and (a2, c) in f and a != a2 and c != c2:
                    out.append(abs(f[(a, c)] + f[(a2, c2)] - f[(a, c2)] - f[(a2, c)]) / float(t.f[b].std()))
        return max(out)
    assert contrast(tb) < 0.05 < contrast(joint)
