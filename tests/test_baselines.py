import numpy as np
import torch
from botorch.optim import optimize_acqf_discrete

from icee_bo import Optimizer
from icee_bo.baselines import GPEI, GPThompson, ICEEAcquisition, RandomSearch
from icee_bo.candidates import to_unit_cube
from icee_bo.core.proposer import History


def test_botorch_adapter_picks_the_same_point(tiny_model):
    rng = np.random.default_rng(0)
    X = rng.random((300, 3)) * 10 - 5  # original units, not the unit cube
    index = np.array([3, 50, 120, 7])
    y = np.array([1.0, -0.5, 0.3, 2.0])
    opt = Optimizer(model=tiny_model, mode="greedy")
    state = opt.prepare(to_unit_cube(X))
    expected = int(opt.propose(state, History.of(index, y, 300), 1, np.random.default_rng(0))[0])
    acq = ICEEAcquisition(opt, X, index, y)
    free = np.setdiff1d(np.arange(300), index)
    x, _ = optimize_acqf_discrete(acq, q=1, choices=torch.as_tensor(X[free]))
    assert np.allclose(x.numpy()[0], X[expected])


def test_gp_baselines_run_and_improve_on_random():
    rng = np.random.default_rng(1)
    X = rng.random((256, 2))
    f = lambda x: float(((x - np.array([0.7, 0.2])) ** 2).sum())
    vals = np.array([f(x) for x in X])
    for m in (GPEI(), GPThompson()):
        r = m.minimize(f, X, budget=12, seed=0, initial_indices=[0])
        assert len(set(r.indices.tolist())) == 12
        assert r.best_y <= np.quantile(vals, 0.02)
    r = RandomSearch().minimize(f, X, budget=12, seed=0, initial_indices=[0])
    assert r.indices[0] == 0


def test_botorch_adapter_supports_q_greater_than_one_with_x_pending(tiny_model):
    rng = np.random.default_rng(0)
    X = rng.random((120, 2)) * 4 - 2
    index, y = np.array([3, 50]), np.array([0.4, -0.1])
    acq = ICEEAcquisition(Optimizer(model=tiny_model, mode="greedy", batch="fantasy"), X, index, y)
    free = np.setdiff1d(np.arange(120), index)
    x, _ = optimize_acqf_discrete(acq, q=4, choices=torch.as_tensor(X[free]))
    picked = [int(np.argmin(((X - r.numpy()) ** 2).sum(1))) for r in x]
    # BoTorch's sequential greedy with X_pending = the fantasy batch of the same optimiser
    opt = Optimizer(model=tiny_model, mode="greedy", batch="fantasy")
    state = opt.prepare(to_unit_cube(X))
    assert sorted(picked) == sorted(opt.propose(state, History.of(index, y, 120), 4, np.random.default_rng(0)).tolist())


def test_gp_baselines_ask_batches_in_a_campaign():
    from icee_bo import Campaign
    from icee_bo.baselines import GPEI, GPUCB

    X = np.random.default_rng(0).random((150, 2))
    for M in (GPEI, GPUCB, GPThompson):
        camp = Campaign(X, seed=0, optimizer=M())
        first = camp.ask(2)
        camp.tell(first[0], 1.0)  # first[1] stays pending
        batch = camp.ask(4)
        assert len(set(batch)) == 4 and not set(batch) & set(first)


def test_gp_baselines_decide_on_one_thread_for_small_sets(monkeypatch):
    # issue 17: GP-EI oversubscribed shared cores (2.6 s against 0.12 s per decision); like ICEE it now
    # uses one thread below 4,096 candidates, and leaves torch's setting as it found it
    import torch

    from icee_bo.baselines import GPEI, GPThompson

    seen = []
    real = torch.set_num_threads
    monkeypatch.setattr(torch, "set_num_threads", lambda n: (seen.append(n), real(n))[1])
    before = torch.get_num_threads()
    X = np.random.default_rng(0).random((64, 2))
    for opt in (GPEI(), GPThompson()):
        seen.clear()
        opt.minimize(lambda x: float(((x - 0.3) ** 2).sum()), X, budget=4, seed=0)
        assert torch.get_num_threads() == before
        assert before == 1 or 1 in seen
