import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from icee_bo import Optimizer
from icee_bo.baselines import RandomSearch
from icee_bo.benchmarks import build_tasks, initial_indices, make_task, regret_curves
from icee_bo.checkpoints import FORMAT_VERSION, load_model, shipped_model_path, shipped_models
from icee_bo.routing import ROUTES, default_identity


def test_shipped_models_are_small_and_versioned():
    assert {r.model for r in ROUTES} <= set(shipped_models())
    for name in shipped_models():
        folder = shipped_model_path(name)
        assert (folder / "model.safetensors").stat().st_size < 20 * 2**20
        assert json.loads((folder / "config.json").read_text())["format_version"] == FORMAT_VERSION


def test_the_default_routes_by_width_grids_and_categorical_columns():
    opt = Optimizer()
    rng = np.random.default_rng(0)
    X = rng.random((64, 3))
    late, v10, v18, v19, v3 = opt.models
    assert [(r.model, r.acquisition) for r in opt.routes] == [("v10-s27067", "ei"), ("v10", "pi"), ("v18", "pi"),
                                                              ("v19", "pi"), ("v3", "ei")]
    assert v10.cfg.d_max == 8 and late.cfg.d_max == 8 and v18.cfg.categorical and not v10.cfg.categorical
    assert opt.prepare(X).model is v10 and opt.prepare(X).acquisition == "pi"  # continuous, 3-8-D
    assert opt.prepare(X[:, :2]).model is late and opt.prepare(X[:, :2]).acquisition == "ei"  # continuous 2-D
    assert opt.prepare(X[:, :1]).model is v3 and opt.prepare(X[:, :1]).acquisition == "ei"  # 1-D
    assert opt.prepare(np.column_stack([X[:, 0], rng.integers(0, 2, 64)]), np.array([False, True])).model is v3
    codes = X.copy()
    codes[:, 1] = rng.integers(0, 3, 64) / 2  # a categorical column of 3 levels: v10 reads its codes
    assert opt.prepare(codes, np.array([False, True, False])).model is v10
    codes[:5, 1] = [0.0, 0.25, 0.5, 0.75, 1.0]  # 5 levels, two of them in one row each: v18 compares them as labels
    assert opt.prepare(codes, np.array([False, True, False])).model is v18
    assert opt.prepare(codes, np.array([False, True, False])).acquisition == "pi"
    assert opt.prepare(codes[:, :2], np.array([False, True])).model is v3  # ... and v3 in 2-D
    grid = X.copy()
    grid[:, 1] = rng.integers(0, 5, 64) / 4  # an ordinal column with 5 repeated levels: a grid or table
    assert opt.prepare(grid).model is v10  # a numeric table of 3-8 columns
    assert opt.prepare(grid[:, :2]).model is late and opt.prepare(grid[:, :2]).acquisition == "ei"  # a 2-D grid
    assert opt.prepare(grid, np.array([False, True, False])).model is v18  # a table with a 5-level categorical column
    assert opt.prepare(np.column_stack([grid] * 3), np.array([False, True, False] * 3)).model is v3  # ... of 9 columns
    assert opt.prepare(np.column_stack([grid, rng.integers(0, 2, 64)]), np.array([False] * 3 + [True])).model is v10
    wide = rng.random((64, 12))
    assert opt.prepare(wide).model is v19 and opt.prepare(wide).acquisition == "pi"  # continuous, 9-16-D
    assert opt.prepare(rng.random((64, 9))).model is v19 and opt.prepare(rng.random((64, 16))).model is v19
    assert opt.prepare(np.column_stack([wide, grid[:, 1]])).model is v3  # a 13-column table
    assert opt.prepare(np.column_stack([wide, rng.integers(0, 2, 64)]), np.array([False] * 12 + [True])).model is v3
    assert opt.prepare(rng.random((16, 3))).model is v10  # few rows, all distinct: still continuous
    assert Optimizer(shortlist="auto").prepare(X).model.cfg.screen  # the cascade needs a first stage
    with pytest.raises(AttributeError, match="routes"):
        opt.model
    assert Optimizer(model="v2").model.cfg.d_max == 8  # a shipped model by name, from any folder




def test_the_default_leaves_a_plateau_of_tied_scores():
    """svc-kernel-wine (4-level kernel column, cross-validated scores with long ties), seed 3 as the benchmark runs
    it: the stop-33 route (v17) walked a ridge of configurations tied at its incumbent's score and ended 100
    evaluations with 521 of the 1,728 configurations better than its best (issue 18)."""
    task = make_task({"kind": "hpo", "benchmark": "sklearn-grids", "dataset": "svc-kernel-wine", "noisy": False})
    init = initial_indices(task.design_key or task.name, len(task.X), 3, 1)
    res = Optimizer().minimize(lambda i: float(task.values[i]), task.X, budget=100, seed=3, initial_indices=init,
                               by_index=True, categorical=list(task.categorical))
    better = int((task.values < task.values[res.indices].min()).sum())
    assert better <= 17  # at most 1% of the table



@pytest.mark.parametrize("acquisition", ["pi", "ei"])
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


def _mean_fraction_better(specs, seeds, optimizers: dict, budgets) -> dict:
    """Each optimiser's mean fraction of the candidates better than its best at each of ``budgets``, over the tasks of
    ``specs`` and ``seeds`` (the same first point for all)."""
    better = {label: [] for label in optimizers}
    for spec in specs:
        task = make_task(spec)
        for seed in seeds:
            init = initial_indices(task.name, len(task.X), seed)
            for label, opt in optimizers.items():
                res = opt.minimize(lambda i: float(task.values[i]), task.X, budget=max(budgets), seed=seed,
                                   initial_indices=init, by_index=True)
                frac = regret_curves(task.values, res.indices)[1]
                better[label].append([frac[b - 1] for b in budgets])
    return {label: np.mean(v, axis=0) for label, v in better.items()}


def test_the_wide_route_beats_v3_and_random_search_on_12_d_test_functions():
    """Continuous 9-16-D sets go to v19's PI policy: on the 12-D forms of the synthetic-wide suite's functions it
    must leave fewer candidates better than its best than v3's EI head (their previous route) and than random search
    (mean over functions and seeds at 25 evaluations, 512 candidates)."""
    names = ["Ackley", "Levy", "Rosenbrock", "StyblinskiTang", "Griewank", "Rastrigin", "Powell", "DixonPrice"]
    specs = [s for s in build_tasks("synthetic-wide", functions=names, n=512) if s["dim"] == 12]
    mean = _mean_fraction_better(specs, (0, 1), {"default": Optimizer(), "v3": Optimizer(model="v3"),
                                                 "random": RandomSearch()}, (25,))
    assert mean["default"][0] < 0.7 * mean["v3"][0] and mean["default"][0] < 0.5 * mean["random"][0], mean


def test_the_2d_route_beats_v3_on_lattices_of_the_2d_test_functions():
    """Numeric 2-D grids go to v10-s27067's EI head with the continuous 2-D sets: on the grid-d2 suite's 16 x 16
    lattices it must leave fewer candidates better than its best than v3's EI head (their previous route), mean over
    the 12 functions and 3 seeds at 10 and at 25 evaluations."""
    from icee_bo.benchmarks.scoreboard import SCOREBOARD

    entry = next(e for e in SCOREBOARD if e.name == "grid-d2")
    mean = _mean_fraction_better(entry.specs(quick=False), (0, 1, 2),
                                 {"default": Optimizer(), "v3": Optimizer(model="v3")}, (10, 25))
    assert (mean["default"] < mean["v3"]).all(), mean


def test_the_v10_route_reads_categorical_codes_as_coordinates():
    # v10 has no categorical inputs: a flagged column's codes are scored as the ordinal coordinate they are
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.random(200), rng.integers(0, 3, 200) / 2, rng.random(200)])
    index, y = rng.choice(200, 12, replace=False), rng.standard_normal(12)
    routed, alone = Optimizer(), Optimizer(model="v10")
    flagged = routed.prepare(X, np.array([False, True, False]))
    assert flagged.cat is None  # no flags reach a model that cannot read them
    assert torch.equal(routed.log_scores(flagged, index, y), alone.log_scores(alone.prepare(X), index, y))
    # relabelling the levels moves the coordinate, so (unlike v3's) the scores change
    relabelled = X.copy()
    relabelled[:, 1] = np.array([2, 0, 1])[np.rint(X[:, 1] * 2).astype(int)] / 2
    other = routed.log_scores(routed.prepare(relabelled, np.array([False, True, False])), index, y)
    assert not torch.allclose(other, routed.log_scores(flagged, index, y))


def test_v3_decisions_are_invariant_to_increasing_transforms():
    # v3's rank-only value features: log, power and exponential views of the objective are one problem
    # (v2, the default's route for continuous sets with d <= 8, reads z-scores too and is not invariant)
    task = make_task(build_tasks("gp-prior", dims=(3,), n=512, count=1)[0])
    v = task.values - task.values.min() + 1e-3
    init = initial_indices(task.name, len(task.X), 0)
    runs = [Optimizer(model="v3").minimize(lambda i: float(g(v[i])), task.X, budget=25, seed=0, initial_indices=init,
                                 by_index=True).indices
            for g in (lambda u: u, np.log, lambda u: u ** 4, lambda u: np.exp(5 * u))]
    assert all(np.array_equal(r, runs[0]) for r in runs[1:])


def test_v3_reads_16_dimensions_and_categorical_flags():
    cfg = load_model("v3").cfg
    assert cfg.d_max >= 16 and cfg.categorical and cfg.screen


def test_a_campaign_saved_with_the_old_default_names_the_model_to_load_it_with(tmp_path):
    # before the routed default, Optimizer() was v3 alone: such a file names v3, and loads with it
    import json

    from icee_bo import Campaign
    from icee_bo.checkpoints import read_config
    from icee_bo.errors import CampaignFileError

    X = np.random.default_rng(0).random((32, 3))
    camp = Campaign(X, seed=0)
    camp.tell(0, 1.0)
    camp.save(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    data["settings"]["optimizer"]["model_sha256"] = read_config("v3")["weights_sha256"]
    (tmp_path / "c.json").write_text(json.dumps(data))
    with pytest.raises(CampaignFileError, match="Optimizer\\(model='v3'"):
        Campaign.load(tmp_path / "c.json")
    again = Campaign.load(tmp_path / "c.json", optimizer=Optimizer(model="v3"))
    assert again.history[0]["value"] == 1.0


def test_the_default_identity_changes_with_its_routing_rules_not_only_its_weights():
    # the same weights routed otherwise decide otherwise: benchmark runs are keyed by this identity and a
    # saved campaign is checked against it, so a routing change must not pass for the routing before it
    base = default_identity()
    assert Optimizer().digest() == base
    for change in (dict(categorical_levels=5), dict(acquisition={"ei": "pi"}.get(ROUTES[0].acquisition, "ei")),
                   dict(d_max=ROUTES[0].d_max + 1),
                   dict(grid=not ROUTES[0].grid)):
        assert default_identity((replace(ROUTES[0], **change),) + ROUTES[1:]) != base, change
    assert default_identity(ROUTES[::-1]) != base  # the order decides which route serves a set first


def test_a_campaign_saved_under_another_routing_says_how_to_go_on(tmp_path):
    import hashlib
    import json

    from icee_bo import Campaign
    from icee_bo.checkpoints import read_config
    from icee_bo.errors import CampaignFileError

    camp = Campaign(np.random.default_rng(0).random((32, 3)), seed=0)
    camp.tell(0, 1.0)
    camp.save(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    # the identity stop 26 saved: the same weights, hashed without the routing rules
    old = hashlib.sha256("".join(read_config(r.model)["weights_sha256"] for r in ROUTES).encode()).hexdigest()
    data["settings"]["optimizer"]["model_sha256"] = old
    (tmp_path / "c.json").write_text(json.dumps(data))
    with pytest.raises(CampaignFileError, match=r"routing rules\) changed.*optimizer=Optimizer\(\)"):
        Campaign.load(tmp_path / "c.json")
    assert Campaign.load(tmp_path / "c.json", optimizer=Optimizer()).history[0]["value"] == 1.0
