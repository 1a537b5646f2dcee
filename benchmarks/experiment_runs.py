"""What the decision-rule experiments share (``pool_subsample.py``, ``trust_region.py``, ``acquisition_switch.py``): run a modified default
on a suite's committed tasks, seeds and first points, and set its runs against the committed default, GP-EI and
TPE runs of the same tasks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.runner import initial_indices, read_records, regret_curves
from icee_bo.benchmarks.scoreboard import floored_ratio
from icee_bo.benchmarks.suites import make_task
from icee_bo.routing import default_identity

ROOT = Path(__file__).resolve().parent / "results" / "scoreboard"
PEERS = ("icee-greedy", "gp-ei", "tpe")  # the committed runs an experiment is set against


def run_suite(opt, suite: str, budget: int, seeds: list[int], out: Path) -> None:
    """Run ``opt`` on every (task, seed) of ``suite`` with a committed GP-EI run (same first point and
    observation noise), writing ``out`` (JSON: task, seed, n, scale_free, indices per run)."""
    recs = read_records(ROOT / suite)
    pairs = sorted({(r["task"], r["seed"]): r["spec"] for r in recs
                    if r.get("status") == "ok" and r["method"] == "gp-ei" and r["seed"] in seeds}.items())
    runs = []
    for (name, seed), spec in pairs:
        task = make_task(spec)
        init = initial_indices(task.design_key or task.name, len(task.X), seed, 1)
        obs_rng = np.random.default_rng([seed, 99])
        res = opt.minimize(lambda i: task.observe(i, obs_rng), task.X, budget=min(budget, len(task.X)), seed=seed,
                           initial_indices=init, by_index=True, categorical=list(task.categorical) or None)
        frac = regret_curves(task.values, res.indices)[1]
        runs.append(dict(task=name, seed=seed, n=len(task.X), scale_free=frac.tolist(), indices=res.indices.tolist()))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(runs))


def paired_with_peers(path: Path) -> tuple[list, dict, list[int]]:
    """The experiment's runs in ``path`` that have a committed run of every peer, the peers' scale-free curves by
    ``(method, task, seed)`` (the default's: the shipped default's identity), and the budgets they reach."""
    runs, ident = json.loads(path.read_text()), default_identity()
    base = {}
    for r in read_records(ROOT / path.stem):
        if r.get("status") == "ok" and (r["method"] in PEERS[1:] or (r["method"] == PEERS[0] and r.get("model") == ident)):
            base[(r["method"], r["task"], r["seed"])] = r["scale_free"]
    runs = [r for r in runs if all((m, r["task"], r["seed"]) in base for m in PEERS)]
    return runs, base, [b for b in (10, 25, 50, 100) if b <= len(runs[0]["scale_free"])]


def ratio_cells(runs: list, base: dict, budgets: list[int]) -> list[str]:
    """The scoreboard's ratios of mean regret, per budget: experiment / default, experiment / GP-EI,
    default / GP-EI, experiment / TPE, default / TPE (each a ``" / "``-joined cell)."""
    n = float(np.mean([r["n"] for r in runs]))
    mean = lambda src, b: float(np.mean([src(r)[b - 1] for r in runs]))
    cols: list[list[str]] = [[] for _ in range(5)]
    for b in budgets:
        mine = mean(lambda r: r["scale_free"], b)
        ref, gp, tpe = (mean(lambda r, m=m: base[(m, r["task"], r["seed"])], b) for m in PEERS)
        for col, (a, c) in zip(cols, ((mine, ref), (mine, gp), (ref, gp), (mine, tpe), (ref, tpe))):
            col.append(f"{floored_ratio(a, c, n):.2f}")
    return [" / ".join(c) for c in cols]


def paired_geomean(runs: list, base: dict, b: int) -> str:
    """Geometric mean over runs of experiment / default regret at ``b`` (each floored at half a candidate), and
    the wins-losses."""
    logs = []
    for r in runs:
        floor = 0.5 / r["n"]
        a, ref = max(r["scale_free"][b - 1], floor), max(base[(PEERS[0], r["task"], r["seed"])][b - 1], floor)
        logs.append(np.log(a / ref))
    logs = np.array(logs)
    return f"{np.exp(logs.mean()):.2f} ({int((logs < 0).sum())}-{int((logs > 0).sum())})"


def paired_table(folder: Path, name: str) -> str:
    """A table of every suite's runs in ``folder`` (one ``<suite>.json`` each) against the default run by run
    (:func:`paired_geomean`) and the scoreboard's ratios of mean regret (:func:`ratio_cells`); ``name`` heads the
    experiment's columns."""
    lines = [f"| suite | runs | budgets | {name} / default, run by run (wins-losses) | {name} / default | "
             f"{name} / GP-EI | default / GP-EI | {name} / TPE | default / TPE |", "|---|---|---|---|---|---|---|---|---|"]
    for f in sorted(folder.glob("*.json")):
        runs, base, budgets = paired_with_peers(f)
        paired = " / ".join(paired_geomean(runs, base, b) for b in budgets)
        lines.append(f"| {f.stem} | {len(runs)} | {'/'.join(map(str, budgets))} | {paired} | "
                     + " | ".join(ratio_cells(runs, base, budgets)) + " |")
    return "\n".join(lines)


def cli(doc: str, knob: str, default: int, make_optimizer, prefix: str, label: str) -> None:
    """An experiment's command line. ``run --suite S --<knob> K --budget B --seeds ...`` runs
    ``make_optimizer(K)`` on the suite into ``experiments/<prefix>-K/S.json``; ``table --<knob> K`` prints
    :func:`paired_table` of that folder, ``label`` heading the experiment's columns. One thread per run."""
    import argparse

    import torch

    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--suite", required=True)
    r.add_argument(f"--{knob}", type=int, default=default)
    r.add_argument("--budget", type=int, default=50)
    r.add_argument("--seeds", type=int, nargs="+", default=[0])
    t = sub.add_parser("table")
    t.add_argument(f"--{knob}", type=int, default=default)
    a = p.parse_args()
    torch.set_num_threads(1)
    k = getattr(a, knob)
    folder = ROOT / "experiments" / f"{prefix}-{k}"
    if a.cmd == "run":
        run_suite(make_optimizer(k), a.suite, a.budget, a.seeds, folder / f"{a.suite}.json")
    else:
        print(paired_table(folder, label))
