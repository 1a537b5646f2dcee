"""The scoreboard: one model and acquisition against GP-EI, Optuna's TPE and random search on every suite.

Each suite is a fixed list of (task, seed) runs; the *quick* form is a subset of them (fewer
functions or seeds) for model selection, the *full* form makes the committed tables. Runs live in
``<root>/<suite>/runs.jsonl`` and are never repeated: baseline runs are computed once (seeded from
the committed v3 folders where those hold the same runs) and shared by every model, so a model
costs only its own runs.

Metric: the scale-free regret of the benchmark runner (the fraction of the pool strictly better
than the best value found), averaged over the paired runs (the (task, seed) pairs that every
method finished). A ratio is ICEE's mean over the peer's, each mean floored at half a candidate
(``0.5 / N``), so two methods that both found the optimum read 1.0 rather than 0/0. Below 1 is better.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from icee_bo.benchmarks.runner import RUN_FILES, model_identity, read_records, run_all
from icee_bo.benchmarks.suites import build_tasks
from icee_bo.errors import InputError

__all__ = ["SCOREBOARD", "ScoreSuite", "run_scoreboard", "scoreboard_table", "floored_ratio", "PEERS", "suite_records",
           "paired_runs", "ConfigSpec", "parse_config"]

PEERS = ("gp-ei", "tpe", "random")


@dataclass(frozen=True)
class ScoreSuite:
    """One scoreboard suite: ``build_tasks(suite, **kwargs)``; the quick form keeps ``quick_count``
    tasks (None: all) and ``quick_seeds``; ``cache`` is a committed folder whose baseline runs are reused."""

    name: str
    suite: str
    kwargs: dict
    budget: int
    seeds: tuple[int, ...]
    quick_seeds: tuple[int, ...]
    quick_count: int | None = None
    cache: str | None = None
    d: int = 8  # the largest input dimension among the suite's tasks
    budgets: tuple[int, ...] = field(default=())

    def specs(self, quick: bool) -> list[dict]:
        specs = build_tasks(self.suite, **self.kwargs)
        return specs[: self.quick_count] if quick and self.quick_count else specs

    def report_budgets(self) -> tuple[int, ...]:
        return self.budgets or ((10, 25, 50, 100) if self.budget >= 100 else (10, 25, 50))


_V3 = "benchmarks/results/v3"
# the sklearn-grids tables (benchmarks/make_sklearn_grids.py), by suite: the first six, four with a categorical
# column of four levels, and six of two numeric columns
_GRIDS = ["extratrees-make-classification", "hgb-breast-cancer", "knn-diabetes", "krr-friedman1", "sgd-digits",
          "svc-breast-cancer"]
_GRIDS_CAT4 = ["knn-metric-wine", "sgd-penalty-wine", "svc-kernel-wine", "tree-criterion-diabetes"]
_SKLEARN_GRIDS_D2 = ["svc-rbf-breast-cancer-2d", "krr-rbf-friedman1-2d", "svr-diabetes-2d", "tree-diabetes-2d", "knn-friedman1-2d",
             "elasticnet-diabetes-2d"]
_LATTICE_FUNCTIONS_D2 = ["Branin", "SixHumpCamel", "Ackley", "Levy", "Rosenbrock", "Michalewicz", "DropWave", "EggHolder", "HolderTable",
            "StyblinskiTang", "Beale", "Griewank"]
SCOREBOARD = (
    # the gp-prior and synthetic suites are cheap, so their quick form is their full form: one seed of
    # the synthetic suite read 2-3x off its five (benchmarks/results/scoreboard/README.md)
    ScoreSuite("gp-d2", "gp-prior", {"dims": (2,), "count": 50}, 50, (0,), (0,), None, f"{_V3}/gp-prior-d2"),
    ScoreSuite("gp-d4", "gp-prior", {"dims": (4,), "count": 30}, 50, (0,), (0,), None, f"{_V3}/gp-prior-d4"),
    ScoreSuite("gp-d8", "gp-prior", {"dims": (8,), "count": 30}, 50, (0,), (0,), None, f"{_V3}/gp-prior-d8"),
    ScoreSuite("gp-d16", "gp-prior", {"dims": (16,), "count": 30}, 50, (0,), (0,), 5, d=16),
    ScoreSuite("gp-d2-noisy", "gp-prior", {"dims": (2,), "count": 30, "variant": "noisy"}, 50, (0,), (0,), 12),
    ScoreSuite("synthetic", "synthetic", {}, 50, (0, 1, 2, 3, 4), (0, 1, 2, 3, 4), None, f"{_V3}/synthetic-all-dims"),
    # the test functions of a free dimension at 10-16 columns (17 tasks): the numeric sets above 8 columns that are
    # not GP draws (every other such suite is FCNet's 9-column tables)
    ScoreSuite("synthetic-wide", "synthetic-wide", {}, 50, (0, 1, 2, 3, 4), (0, 1, 2, 3, 4), None, d=16),
    # the 2-D test functions on a 16 x 16 lattice (12 tasks): 2-column grids, as hyperparameter grids often are,
    # which the routing tells apart from continuous 2-D sets
    ScoreSuite("grid-d2", "synthetic", {"functions": _LATTICE_FUNCTIONS_D2, "design": "grid", "n": 256, "standard_dims_only": True},
               50, (0, 1, 2, 3, 4), (0, 1, 2, 3, 4), None, d=2),
    ScoreSuite("hpobench", "hpobench", {}, 100, (0, 1, 2, 3, 4), (0,), None, f"{_V3}/hpobench"),
    ScoreSuite("fcnet", "fcnet", {}, 100, (0, 1, 2, 3, 4), (0,), None, f"{_V3}/fcnet", d=9),
    ScoreSuite("nasbench201", "nasbench201", {}, 100, (0, 1, 2, 3, 4), (0,), None, f"{_V3}/nasbench201"),
    ScoreSuite("hpobench-noisy", "hpobench", {"noisy": True}, 100, (0, 1, 2), (0,), None, f"{_V3}/hpobench-noisy"),
    ScoreSuite("fcnet-noisy", "fcnet", {"noisy": True}, 100, (0, 1), (0,), None, f"{_V3}/fcnet-noisy", d=9),
    # small grids (500-1,536 rows), so the quick form keeps all five seeds
    ScoreSuite("sklearn-grids", "sklearn-grids", {"datasets": _GRIDS}, 100, (0, 1, 2, 3, 4), (0, 1, 2, 3, 4), None, d=5),
    # two numeric hyperparameters each (320-576 rows, cross-validated scores with ties): the 2-column grids of
    # hyperparameters, where grid-d2's smooth lattices alone decided the 2-D grid route
    ScoreSuite("sklearn-grids-d2", "sklearn-grids", {"datasets": _SKLEARN_GRIDS_D2}, 100, (0, 1, 2, 3, 4), (0, 1, 2, 3, 4), None,
               d=2),
    # the same tables with each categorical column's levels relabelled at random (one task per order): a
    # default that reads a category's codes as a number must not win by the tables' own (alphabetical) order
    ScoreSuite("sklearn-grids-relabelled", "sklearn-grids", {"datasets": _GRIDS, "level_orders": (1, 2, 3, 4, 5)}, 100,
               (0,), (0,), None, d=5),
    # grids whose categorical column has four unordered levels (a kernel, a metric, a penalty, a split criterion),
    # in their own order and two relabellings: where the routing's limit on categorical levels is decided
    ScoreSuite("sklearn-grids-cat4", "sklearn-grids", {"datasets": _GRIDS_CAT4, "level_orders": (0, 1, 2)}, 100,
               (0, 1), (0, 1), None, d=4),
    ScoreSuite("nasbench201-relabelled", "nasbench201", {"level_orders": (1, 2, 3)}, 100, (0, 1, 2), (0,), None, d=6),
    # ordered grid columns of 4 and 5 levels declared categorical and relabelled: where reading codes as numbers
    # (v10) against comparing them as labels (v3) is decided for columns of more than 3 levels
    ScoreSuite("sklearn-grids-nominal", "sklearn-grids",
               {"datasets": ["hgb-breast-cancer", "extratrees-make-classification", "sgd-digits"],
                "nominal": {"hgb-breast-cancer": ["max_leaf_nodes"], "extratrees-make-classification": ["max_features"],
                            "sgd-digits": ["l1_ratio"]}, "level_orders": (1, 2, 3, 4, 5)}, 100, (0,), (0,), None, d=5),
)


class ConfigSpec(NamedTuple):
    """One ICEE configuration named on a benchmark script's command line (:func:`parse_config`)."""

    label: str
    model: str | None  # a shipped name or a checkpoint folder; None: the shipped default's routes
    acquisition: str | None  # None: the model's default


def parse_config(text: str) -> ConfigSpec:
    """``LABEL=MODEL:ACQUISITION`` as :class:`ConfigSpec`; ``default`` for the model or the acquisition
    means None (``Optimizer()``'s routes, the model's own acquisition). The benchmark scripts'
    argparse ``type``.

    >>> parse_config("v19=models/v19-wide:pi")
    ConfigSpec(label='v19', model='models/v19-wide', acquisition='pi')
    >>> parse_config("ref=default:default")
    ConfigSpec(label='ref', model=None, acquisition=None)
    """
    label, eq, rest = text.partition("=")
    model, colon, acq = rest.rpartition(":")
    if not (eq and colon and label and model and acq):
        raise InputError(f"a configuration is LABEL=MODEL:ACQUISITION (e.g. v19=models/v19-wide:pi), got {text!r}")
    return ConfigSpec(label, None if model == "default" else model, None if acq == "default" else acq)


def icee_method(acquisition: str | None) -> str:
    """The runner's method name for greedy ICEE with ``acquisition`` (None: the model's default)."""
    return "icee-greedy" if acquisition is None else f"icee-greedy-{acquisition}"


def _seed_baselines(cache: str | None, folder: Path) -> None:
    """Copy the committed baseline (non-ICEE) runs of ``cache`` into a new ``folder``."""
    has_runs = lambda d: any(Path(d, n).is_file() for n in RUN_FILES)
    if has_runs(folder) or not cache or not has_runs(cache):
        return
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "runs.jsonl", "w") as dst:  # the cache may be runs.jsonl.gz: read_records reads either
        for r in read_records(cache):
            if r["method"] in PEERS:
                dst.write(json.dumps(r) + "\n")


def _model_covers(model: str | None, entry: ScoreSuite) -> bool:
    """Whether the model's d_max covers the suite's largest dimension (the routed default covers all)."""
    from icee_bo.checkpoints import read_config

    return model is None or read_config(model)["model"]["d_max"] >= entry.d


def _selected(entries, suites):
    if suites is None:
        return list(entries)
    names = [e.name for e in entries]
    bad = [s for s in suites if s not in names]
    if bad:
        raise InputError(f"Unknown scoreboard suite(s) {bad}; valid names are {names}")
    return [e for e in entries if e.name in suites]


def run_scoreboard(root: str | Path, model: str | None, acquisition: str | None, quick: bool = True,
                   suites=None, peers=PEERS, jobs: int = 1, progress: bool = False, log=print, seeds=None) -> None:
    """Run the missing runs of ``model``/``acquisition`` and of the ``peers`` on every (selected) suite, on the
    form's seeds or on ``seeds`` (a fresh check on seeds the scoreboard never used)."""
    root = Path(root)
    for e in _selected(SCOREBOARD, suites):
        folder = root / e.name
        if seeds is None:  # the committed baselines hold the form's seeds only
            _seed_baselines(e.cache, folder)
        seeds_e = list(seeds if seeds is not None else e.quick_seeds if quick else e.seeds)
        specs = e.specs(quick)
        methods = list(peers)
        if _model_covers(model, e):
            methods.append(icee_method(acquisition))
        else:
            log(f"{e.name}: the model's d_max is below the suite's dimension; ICEE not run")
        log(f"{e.name}: {len(specs)} tasks x {len(seeds_e)} seeds, methods {methods}")
        run_all(specs, methods, seeds_e, e.budget, folder, jobs=jobs, model=model, progress=progress)


def suite_records(root: str | Path, entry: ScoreSuite, quick: bool, seeds=None) -> list[dict]:
    """The runs in ``root`` of the (task, seed) pairs that ``entry``'s quick or full form holds (``seeds``: these
    seeds instead of the form's, e.g. a fresh check on seeds the scoreboard never used)."""
    seeds = set(seeds if seeds is not None else entry.quick_seeds if quick else entry.seeds)
    specs = entry.specs(quick) if entry.quick_count else None  # gp suites: the runs' specs are the tasks'
    return [r for r in read_records(Path(root) / entry.name) if r["seed"] in seeds and (specs is None or r["spec"] in specs)]


def paired_runs(recs: list[dict], methods: list[str], model_id: str | None, icee: str) -> dict:
    """(task, seed) -> {method: record} for the pairs that every method finished (the ICEE method's
    runs only where they are of the model ``model_id``)."""
    by: dict = {}
    for r in recs:
        if r.get("status") != "ok" or r["method"] not in methods:
            continue
        if r["method"] == icee and r.get("model") != model_id:
            continue
        by.setdefault((r["task"], r["seed"]), {})[r["method"]] = r
    return {k: v for k, v in by.items() if len(v) == len(methods)}


def floored_ratio(a: float, b: float, n: float) -> float:
    """``a / b`` with each floored at half a candidate of ``n`` (two methods that both found the optimum read 1.0)."""
    floor = 0.5 / n
    return max(a, floor) / max(b, floor)


def scoreboard_table(root: str | Path, model: str | None, acquisition: str | None, quick: bool = True,
                     suites=None, label: str | None = None, seeds=None) -> tuple[str, dict]:
    """The markdown table of one model and acquisition, and its summary (geometric means, worst cells), on the
    form's seeds or on ``seeds``."""
    root = Path(root)
    icee = icee_method(acquisition)
    mid = model_identity(model)
    lines = [f"### {label or (model or 'shipped default')} / {acquisition or 'default acquisition'} "
             f"({'quick' if quick else 'full'} form)", "",
             "| suite | runs | budgets | ICEE | GP-EI | TPE | random | ICEE / GP-EI | ICEE / TPE | ICEE / random |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    ratios = {p: [] for p in PEERS}
    for e in _selected(SCOREBOARD, suites):
        pairs = paired_runs(suite_records(root, e, quick, seeds), [icee, *PEERS], mid, icee)
        if not pairs:
            lines.append(f"| {e.name} | 0 | - | not run | | | | | | |")
            continue
        n = float(np.mean([next(iter(v.values()))["n"] for v in pairs.values()]))
        budgets = e.report_budgets()
        means = {m: [float(np.mean([v[m]["scale_free"][min(b, len(v[m]["scale_free"])) - 1] for v in pairs.values()]))
                     for b in budgets] for m in [icee, *PEERS]}
        cells = {}
        for p in PEERS:
            cells[p] = [floored_ratio(a, b, n) for a, b in zip(means[icee], means[p])]
            ratios[p] += [(e.name, b, r) for b, r in zip(budgets, cells[p])]
        f = lambda v: " / ".join(f"{x:.4f}" for x in v)
        g = lambda v: " / ".join(f"{x:.2f}" for x in v)
        lines.append(f"| {e.name} | {len(pairs)} | {'/'.join(map(str, budgets))} | {f(means[icee])} | {f(means['gp-ei'])} | "
                     f"{f(means['tpe'])} | {f(means['random'])} | {g(cells['gp-ei'])} | {g(cells['tpe'])} | {g(cells['random'])} |")
    summary = {}
    for p in PEERS:
        if ratios[p]:
            geo = math.exp(float(np.mean([math.log(r) for _, _, r in ratios[p]])))
            worst = max(ratios[p], key=lambda t: t[2])
            summary[p] = {"geomean": geo, "worst": worst, "cells": len(ratios[p]),
                          "above_1": sum(r > 1 for _, _, r in ratios[p]), "ratios": ratios[p]}
    lines.append("")
    for p, s in summary.items():
        lines.append(f"- vs {p}: geometric mean {s['geomean']:.2f} over {s['cells']} suite-budget cells; worst "
                     f"{s['worst'][2]:.2f} ({s['worst'][0]} @ {s['worst'][1]}); cells above 1: {s['above_1']}")
    return "\n".join(lines) + "\n", summary
