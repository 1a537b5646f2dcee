"""How far from the incumbent each method proposes, by phase of the campaign (issue 18, item 5), from the
scoreboard's committed runs.

    python benchmarks/late_exploration.py --suite hpobench > benchmarks/results/scoreboard/late-exploration.md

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
from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import SCOREBOARD, icee_method, suite_records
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
    p.add_argument("--configs", nargs="*", default=[], help="LABEL=MODEL:ACQUISITION, ICEE checkpoints to add")
    a = p.parse_args(argv)
    entry = next(e for e in SCOREBOARD if e.name == a.suite)
    configs = {"default": ("icee-greedy", model_identity(None))}
    for c in a.configs:
        label, rest = c.split("=", 1)
        model, acq = rest.rsplit(":", 1)
        configs[label] = (icee_method(acq), model_identity(model))
    methods = list(configs) + ["gp-ei", "tpe"]

    def label_of(r) -> str | None:
        if not r["method"].startswith("icee"):
            return r["method"] if r["method"] in methods else None
        model = json.loads(r["key"]).get("model")
        return next((k for k, (m, ident) in configs.items() if m == r["method"] and ident == model), None)

    records = [(label_of(r), r) for r in suite_records(Path(a.root), entry, not a.full) if r["status"] == "ok"]
    records = [(k, r) for k, r in records if k is not None]
    tasks, rows = {}, {m: {ph: [] for ph in PHASES} for m in methods}
    for label, r in records:
        key = repr(sorted(r["spec"].items()))
        if key not in tasks:
            X = np.asarray(make_task(r["spec"]).X, dtype=np.float64)
            tasks[key] = (X, to_unit_cube(X))
        X, U = tasks[key]
        for t, dist in enumerate(_distances(X, U, np.asarray(r["indices"]), np.asarray(r["y"])), start=1):
            for lo, hi in PHASES:
                if lo <= t < hi:
                    rows[label][(lo, hi)].append(dist)
    print(f"Suite {a.suite} ({'full' if a.full else 'quick'} form): distance of each proposal to the incumbent, "
          f"mean by phase\n")
    print("| method | runs | " + " | ".join(f"steps {lo}-{hi - 1}" for lo, hi in PHASES) + " |")
    print("|---|---|" + "---|" * len(PHASES))
    for m in methods:
        runs = sum(k == m for k, _ in records)
        cells = []
        for ph in PHASES:
            v = np.asarray(rows[m][ph], dtype=np.float64).reshape(-1, 2)
            cells.append("-" if not len(v) else f"{v[:, 0].mean():.2f} columns, {v[:, 1].mean():.2f} cube, "
                         f"{(v[:, 0] <= 1).mean():.0%} local")
        print(f"| {m} | {runs} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
