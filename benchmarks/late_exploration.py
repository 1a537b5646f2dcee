"""How far from the incumbent (or from the cube's faces) each method proposes, by phase of the campaign
(issue 18, item 5), from the scoreboard's committed runs.

    python benchmarks/late_exploration.py --suite hpobench > benchmarks/results/scoreboard/late-exploration.md
    python benchmarks/late_exploration.py --suite synthetic --measure face --min-d 3 --configs V7=models/v7-bowl-add:pi

``--measure face``: each proposal's distance to the unit cube's nearest face, per coordinate
(``min(u, 1 - u)``, mean over the columns; 0.25 for a uniform random point), beside the regret at 10.
``--measure quality``: each proposal's quantile in the pool by its true value (0: the best candidate, 0.5: a
random one), beside the regret at 10: whether a method's exploration spends evaluations on poor candidates.

For every run of the shipped default (``icee-greedy`` under the default's identity; ``--configs LABEL=MODEL:ACQ``
adds ICEE checkpoints), GP-EI and TPE: at each
step t the proposal's distance to the incumbent of the first t evaluations, in two units: the number of
columns whose value differs (on grid tables: how many hyperparameters change) and the Euclidean distance in
the unit cube; and the share of proposals within one changed column of the incumbent (a local move). Means by
phase (steps 1-9, 10-24, 25-49, 50-99).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks import make_task
from icee_bo.benchmarks.report import face_distance
from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import SCOREBOARD, icee_method, parse_config, suite_records
from icee_bo.candidates import to_unit_cube

PHASES = ((1, 10), (10, 25), (25, 50), (50, 100))


def _distances(X: np.ndarray, U: np.ndarray, index: np.ndarray, y: np.ndarray):
    """Per step t >= 1: columns changed, unit-cube distance, from the incumbent of the first t evaluations."""
    out = []
    for t in range(1, len(index)):
        inc = index[int(np.argmin(y[:t]))]
        out.append((int((X[index[t]] != X[inc]).sum()), float(np.linalg.norm(U[index[t]] - U[inc]))))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="hpobench")
    p.add_argument("--full", action="store_true", help="every seed (default: the quick form)")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    p.add_argument("--configs", nargs="*", default=[], type=parse_config, help="LABEL=MODEL:ACQUISITION, ICEE checkpoints to add")
    p.add_argument("--measure", choices=("incumbent", "face", "quality"), default="incumbent")
    p.add_argument("--min-d", type=int, default=1, help="only tasks of at least this many columns")
    a = p.parse_args(argv)
    entry = next(e for e in SCOREBOARD if e.name == a.suite)
    configs = {"default": ("icee-greedy", model_identity(None))}
    for label, model, acq in a.configs:
        configs[label] = (icee_method(acq), model_identity(model))
    methods = list(configs) + ["gp-ei", "tpe"]

    def label_of(r) -> str | None:
        if not r["method"].startswith("icee"):
            return r["method"] if r["method"] in methods else None
        model = json.loads(r["key"]).get("model")
        return next((k for k, (m, ident) in configs.items() if m == r["method"] and ident == model), None)

    records = [(label_of(r), r) for r in suite_records(Path(a.root), entry, not a.full) if r["status"] == "ok"]
    records = [(k, r) for k, r in records if k is not None]
    tasks, rows, regret10 = {}, {m: {ph: [] for ph in PHASES} for m in methods}, {m: [] for m in methods}
    for label, r in records:
        key = repr(sorted(r["spec"].items()))
        if key not in tasks:
            task = make_task(r["spec"])
            X = np.asarray(task.X, dtype=np.float64)
            quantile = np.argsort(np.argsort(np.asarray(task.values), kind="stable"), kind="stable") / len(X)
            tasks[key] = (X, to_unit_cube(X), quantile)
        X, U, quantile = tasks[key]
        if X.shape[1] < a.min_d:
            continue
        index = np.asarray(r["indices"])
        if a.measure == "face":
            dists = face_distance(U[index[1:]]).tolist()
        elif a.measure == "quality":
            dists = quantile[index[1:]].tolist()
        else:
            dists = _distances(X, U, index, np.asarray(r["y"]))
        regret10[label].append(max(r["scale_free"][min(9, len(index) - 1)], 0.5 / len(X)))
        for t, dist in enumerate(dists, start=1):
            for lo, hi in PHASES:
                if lo <= t < hi:
                    rows[label][(lo, hi)].append(dist)
    what = {"face": "distance of each proposal to the cube's nearest face (per coordinate)",
            "quality": "each proposal's quantile in the pool by true value (0: best; random: 0.5)",
            "incumbent": "distance of each proposal to the incumbent"}[a.measure]
    print(f"Suite {a.suite} ({'full' if a.full else 'quick'} form{f', d >= {a.min_d}' if a.min_d > 1 else ''}): "
          f"{what}, mean by phase\n")
    phases = [ph for ph in PHASES if any(rows[m][ph] for m in methods)]
    extra = " regret at 10 (geometric mean) |" if a.measure != "incumbent" else ""
    print("| method | runs | " + " | ".join(f"steps {lo}-{hi - 1}" for lo, hi in phases) + f" |{extra}")
    print("|---|---|" + "---|" * (len(phases) + bool(extra)))
    for m in methods:
        runs = len(regret10[m])
        cells = []
        for ph in phases:
            v = np.asarray(rows[m][ph], dtype=np.float64)
            if a.measure != "incumbent":
                cells.append("-" if not len(v) else f"{v.mean():.3f}")
                continue
            v = v.reshape(-1, 2)
            cells.append("-" if not len(v) else f"{v[:, 0].mean():.2f} columns, {v[:, 1].mean():.2f} cube, "
                         f"{(v[:, 0] <= 1).mean():.0%} local")
        if extra:
            cells.append("-" if not runs else f"{np.exp(np.log(regret10[m]).mean()):.4f}")
        print(f"| {m} | {runs} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
