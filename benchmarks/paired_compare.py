"""Paired comparison of (model, acquisition) configurations, run by run, on the scoreboard's runs.

    python benchmarks/paired_compare.py REF=MODEL:ACQ A=MODEL:ACQ [B=...] [--suites ...] [--full]

The scoreboard's ratio of mean regrets is dominated by a few runs that end far from the optimum, so
a 30% difference between two models can be noise. Here each configuration is set against the first
(REF) on the same (task, seed) runs: per suite and budget, the geometric mean over runs of
``regret_A / regret_REF`` (each regret floored at half a candidate, as the scoreboard's ratios are),
with a 95% interval from the standard error of the log ratios, and the runs A wins / loses (ties, e.g.
both at the optimum, are neither). An interval that excludes 1 is a difference the runs support.
MODEL ``default`` is the shipped ``Optimizer()``; ACQ ``default`` the model's own acquisition.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import SCOREBOARD, icee_method, paired_runs, suite_records


def _runs(root: Path, entry, model: str | None, acq: str | None, quick: bool) -> dict:
    """(task, seed) -> (N, scale-free regret curve) of one configuration's finished runs."""
    method = icee_method(acq)
    pairs = paired_runs(suite_records(root, entry, quick), [method], model_identity(model), method)
    return {k: (v[method]["n"], v[method]["scale_free"]) for k, v in pairs.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", help="LABEL=MODEL:ACQUISITION; the first is the reference")
    p.add_argument("--suites", nargs="+", default=["synthetic", "gp-d2", "gp-d4", "gp-d8"])
    p.add_argument("--full", action="store_true")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    a = p.parse_args(argv)
    root = Path(a.root)
    parsed = []
    for c in a.configs:
        label, rest = c.split("=", 1)
        model, acq = rest.rsplit(":", 1)
        parsed.append((label, None if model == "default" else model, None if acq == "default" else acq))
    ref_label = parsed[0][0]
    print(f"Geometric mean of regret / {ref_label}'s regret over paired runs [95% interval], wins-losses against {ref_label}\n")
    entries = [e for e in SCOREBOARD if e.name in a.suites]
    print("| configuration | " + " | ".join(f"{e.name} @ {b}" for e in entries for b in e.report_budgets()) + " | all cells |")
    print("|---|" + "---|" * (sum(len(e.report_budgets()) for e in entries) + 1))
    runs = {label: {e.name: _runs(root, e, m, q, not a.full) for e in entries} for label, m, q in parsed}
    for label, _, _ in parsed[1:]:
        cells, every = [], []
        for e in entries:
            ref, mine = runs[ref_label][e.name], runs[label][e.name]
            keys = sorted(set(ref) & set(mine))
            for b in e.report_budgets():
                if not keys:
                    cells.append("not run")
                    continue
                lr = []
                for k in keys:
                    n, cur_ref = ref[k]
                    floor = 0.5 / n
                    at = lambda c: max(c[min(b, len(c)) - 1], floor)
                    lr.append(math.log(at(mine[k][1]) / at(cur_ref)))
                lr = np.array(lr)
                every.extend(lr.tolist())
                se = lr.std(ddof=1) / math.sqrt(len(lr)) if len(lr) > 1 else math.inf
                m = lr.mean()
                cells.append(f"{math.exp(m):.2f} [{math.exp(m - 1.96 * se):.2f}, {math.exp(m + 1.96 * se):.2f}] "
                             f"{int((lr < 0).sum())}-{int((lr > 0).sum())}")
        total = f"{math.exp(float(np.mean(every))):.2f}" if every else "-"
        print(f"| {label} | " + " | ".join(cells) + f" | {total} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
