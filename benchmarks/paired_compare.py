"""Paired comparison of (model, acquisition) configurations, run by run, on the scoreboard's runs.

    python benchmarks/paired_compare.py REF=MODEL:ACQ A=MODEL:ACQ [B=...] [--suites ...] [--full] [--by-function]
        [--dims D ...] [--seeds S ...] [--distinct] [--means]

The scoreboard's ratio of mean regrets is dominated by a few runs that end far from the optimum, so
a 30% difference between two models can be noise. Here each configuration is set against the first
(REF) on the same (task, seed) runs: per suite and budget, the geometric mean over runs of
``regret_A / regret_REF`` (each regret floored at half a candidate, as the scoreboard's ratios are),
with a 95% interval from the standard error of the log ratios, and the runs A wins / loses (ties, e.g.
both at the optimum, are neither). An interval that excludes 1 is a difference the runs support.
MODEL ``default`` is the shipped ``Optimizer()``, ``sha256:<identity>`` the runs recorded under that identity (e.g. a
previous default's, whose routes have since changed); ACQ ``default`` the model's own acquisition.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import SCOREBOARD, icee_method, paired_runs, parse_config, suite_records


def _runs(root: Path, entry, model: str | None, acq: str | None, quick: bool, dims=None, seeds=None) -> dict:
    """(task, seed) -> (N, scale-free regret curve) of one configuration's finished runs (of tasks whose input
    dimension is in ``dims``, of the ``seeds`` given or the form's)."""
    method = icee_method(acq)
    recs = [r for r in suite_records(root, entry, quick, seeds) if dims is None or r["d"] in dims]
    ident = model[len("sha256:"):] if model and model.startswith("sha256:") else model_identity(model)
    pairs = paired_runs(recs, [method], ident, method)
    return {k: (v[method]["n"], v[method]["scale_free"]) for k, v in pairs.items()}


def _log_ratios(ref: dict, mine: dict, keys: list, budget: int) -> np.ndarray:
    """Per run of ``keys``: log of the regret ratio mine / ref after ``budget`` evaluations, each floored at half a
    candidate."""
    out = []
    for k in keys:
        n, cur_ref = ref[k]
        floor = 0.5 / n
        at = lambda c: max(c[min(budget, len(c)) - 1], floor)
        out.append(math.log(at(mine[k][1]) / at(cur_ref)))
    return np.array(out)


def _distinct(keys: list, *configs: dict) -> list:
    """``keys`` less the runs that repeat one already kept: the same table (the task name up to its ``-order``
    part) and seed with the same regret curve for each of the ``configs``. A table's relabelled level orders give one and the same run to
    a configuration that relabelling cannot change (categorical flags compared by match), so counting each order
    would narrow the interval without new evidence."""
    seen, out = set(), []
    for k in keys:
        sig = (k[0].split("-order")[0], k[1], *(tuple(c[k][1]) for c in configs))
        if sig not in seen:
            seen.add(sig)
            out.append(k)
    return out


def _by_function(runs: dict, parsed: list, entry) -> None:
    """Per function (the task name up to its ``-n<N>`` part), each configuration against the first: the
    geometric mean of the regret ratio at each budget, functions ordered by the first comparison's mean."""
    ref_label = parsed[0][0]
    ref = runs[ref_label][entry.name]
    budgets = entry.report_budgets()
    print(f"\n{entry.name}, per function: regret / {ref_label}'s at " + " / ".join(map(str, budgets)) + "\n")
    print("| function | runs | " + " | ".join(label for label, _, _ in parsed[1:]) + " |")
    print("|---|---|" + "---|" * (len(parsed) - 1))
    rows = []
    for name in sorted({k[0].split("-n")[0] for k in ref}):
        cells, order = [], None
        for label, _, _ in parsed[1:]:
            mine = runs[label][entry.name]
            keys = [k for k in ref if k in mine and k[0].split("-n")[0] == name]
            means = [math.exp(float(_log_ratios(ref, mine, keys, b).mean())) for b in budgets] if keys else []
            order = order if order is not None else (float(np.mean(np.log(means))) if means else 0.0)
            cells.append(" / ".join(f"{m:.2f}" for m in means) if means else "-")
        rows.append((order, f"| {name} | {len(keys)} | " + " | ".join(cells) + " |"))
    for _, row in sorted(rows, reverse=True):
        print(row)


def _means(runs: dict, parsed: list, entries: list, distinct: bool) -> None:
    """Per suite, the mean over the runs every configuration has of the percentage of candidates better than the
    best found, and the worst run's, at each budget: the scoreboard's kind of number (a mean, which a few runs far
    from the optimum dominate), on the runs the paired table compares."""
    print("\nMean % of the candidates better than the best found (worst run's %), over the runs all share\n")
    print("| suite | runs | " + " | ".join(label for label, _, _ in parsed) + " |")
    print("|---|---|" + "---|" * len(parsed))
    for e in entries:
        sets = [runs[label][e.name] for label, _, _ in parsed]
        keys = sorted(set.intersection(*map(set, sets)))
        if distinct:  # one run per table and seed where every configuration gives the same runs across its orders
            keys = _distinct(keys, *sets)
        if not keys:
            continue
        cells = []
        for r in sets:
            at = [[100 * r[k][1][min(b, len(r[k][1])) - 1] for k in keys] for b in e.report_budgets()]
            cells.append(" / ".join(f"{np.mean(v):.2f}" for v in at) + " (" + " / ".join(f"{max(v):.1f}" for v in at) + ")")
        print(f"| {e.name} | {len(keys)} | " + " | ".join(cells) + " |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", type=parse_config, help="LABEL=MODEL:ACQUISITION; the first is the reference")
    p.add_argument("--suites", nargs="+", default=["synthetic", "gp-d2", "gp-d4", "gp-d8"])
    p.add_argument("--full", action="store_true")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    p.add_argument("--by-function", action="store_true", help="also a per-function table of each suite")
    p.add_argument("--dims", type=int, nargs="+", help="only the tasks of these input dimensions (default: all)")
    p.add_argument("--seeds", type=int, nargs="+",
                   help="the runs of these seeds instead of the form's (e.g. fresh seeds in another --root)")
    p.add_argument("--distinct", action="store_true",
                   help="count once the runs of a table's relabelled orders that are the same run for both")
    p.add_argument("--means", action="store_true", help="also each configuration's mean regret on the shared runs")
    a = p.parse_args(argv)
    root = Path(a.root)
    parsed = a.configs  # ConfigSpec(label, model, acquisition) each
    ref_label = parsed[0].label
    print(f"Geometric mean of regret / {ref_label}'s regret over paired runs [95% interval], wins-losses against {ref_label}\n")
    entries = [e for e in SCOREBOARD if e.name in a.suites]
    print("| configuration | " + " | ".join(f"{e.name} @ {b}" for e in entries for b in e.report_budgets()) + " | all cells |")
    print("|---|" + "---|" * (sum(len(e.report_budgets()) for e in entries) + 1))
    runs = {label: {e.name: _runs(root, e, m, q, not a.full, a.dims, a.seeds) for e in entries} for label, m, q in parsed}
    for label, _, _ in parsed[1:]:
        cells, every = [], []
        for e in entries:
            ref, mine = runs[ref_label][e.name], runs[label][e.name]
            keys = sorted(set(ref) & set(mine))
            if a.distinct:
                keys = _distinct(keys, ref, mine)
            for b in e.report_budgets():
                if not keys:
                    cells.append("not run")
                    continue
                lr = _log_ratios(ref, mine, keys, b)
                every.extend(lr.tolist())
                se = lr.std(ddof=1) / math.sqrt(len(lr)) if len(lr) > 1 else math.inf
                m = lr.mean()
                cells.append(f"{math.exp(m):.2f} [{math.exp(m - 1.96 * se):.2f}, {math.exp(m + 1.96 * se):.2f}] "
                             f"{int((lr < 0).sum())}-{int((lr > 0).sum())}")
        total = f"{math.exp(float(np.mean(every))):.2f}" if every else "-"
        print(f"| {label} | " + " | ".join(cells) + f" | {total} |")
    if a.means:
        _means(runs, parsed, entries, a.distinct)
    if a.by_function:
        for e in entries:
            _by_function(runs, parsed, e)
    return 0


if __name__ == "__main__":
    sys.exit(main())
