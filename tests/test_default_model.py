import json

import numpy as np

from icee_bo import Optimizer
from icee_bo.baselines import RandomSearch
from icee_bo.benchmarks import build_tasks, initial_indices, make_task, regret_curves
from icee_bo.checkpoints import FORMAT_VERSION, default_model_path


def test_shipped_model_is_small_and_versioned():
    folder = default_model_path()
    assert (folder / "model.safetensors").stat().st_size < 20 * 2**20
    assert json.loads((folder / "config.json").read_text())["format_version"] == FORMAT_VERSION


import pytest


@pytest.mark.parametrize("acquisition", Optimizer().model.cfg.acquisitions)
def test_shipped_model_beats_random_search_on_gp_functions(acquisition):
    budget = 30
    icee, rand = [], []
    opt = Optimizer(acquisition=acquisition)
    for spec in build_tasks("gp-prior", dims=(2,), n=512, count=12):
        task = make_task(spec)
        f = lambda i: float(task.values[i])
        init = initial_indices(task.name, len(task.X), 0)
        res = opt.minimize(f, task.X, budget=budget, seed=0, initial_indices=init, by_index=True)
        icee.append(regret_curves(task.values, res.indices)[0][-1])
        for s in range(5):
            r = RandomSearch().minimize(f, task.X, budget=budget, seed=s, initial_indices=init, by_index=True)
            rand.append(regret_curves(task.values, r.indices)[0][-1])
    assert np.mean(icee) < 0.5 * np.mean(rand), (np.mean(icee), np.mean(rand))


def test_shipped_model_decisions_are_invariant_to_increasing_transforms():
    # rank-only value features: log, power and exponential views of the objective are one problem
    task = make_task(build_tasks("gp-prior", dims=(3,), n=512, count=1)[0])
    v = task.values - task.values.min() + 1e-3
    init = initial_indices(task.name, len(task.X), 0)
    runs = [Optimizer().minimize(lambda i: float(g(v[i])), task.X, budget=25, seed=0, initial_indices=init,
                                 by_index=True).indices
            for g in (lambda u: u, np.log, lambda u: u ** 4, lambda u: np.exp(5 * u))]
    assert all(np.array_equal(r, runs[0]) for r in runs[1:])


def test_shipped_model_reads_16_dimensions_and_categorical_flags():
    cfg = Optimizer().model.cfg
    assert cfg.d_max >= 16 and cfg.categorical and cfg.screen
