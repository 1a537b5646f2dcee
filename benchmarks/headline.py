"""The headline table: ICEE (greedy, default acquisition) against GP-EI, with ratios, per suite.

    python benchmarks/headline.py benchmarks/results/v2 > benchmarks/results/v2/headline.md
    python benchmarks/headline.py benchmarks/results/v3 icee-greedy icee-greedy-exact > benchmarks/results/v3/headline.md

Further arguments name the ICEE methods to tabulate (default ``icee-greedy``); suites without
runs are left out.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks import read_records
from icee_bo.benchmarks.runner import RUN_FILES

SUITES = [("gp-prior-d2", "GP prior d=2, 50 functions", "regret", (10, 25, 50)),
          ("gp-prior-d4", "GP prior d=4, 30 functions", "regret", (10, 25, 50)),
          ("gp-prior-d6", "GP prior d=6, 30 functions", "regret", (10, 25, 50)),
          ("gp-prior-d8", "GP prior d=8, 30 functions", "regret", (10, 25, 50)),
          ("gp-prior-d12", "GP prior d=12, 20 functions", "regret", (10, 25, 50)),
          ("synthetic-all-dims", "27 BoTorch tasks x 5 seeds", "regret", (10, 25, 50)),
          ("hpobench", "HPOBench MLP, 8 x 5 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("fcnet", "FCNet, 4 x 5 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("nasbench201", "NAS-Bench-201, 3 x 5 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("hpobench-noisy", "HPOBench MLP noisy, 8 x 3 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("fcnet-noisy", "FCNet noisy, 4 x 2 (scale-free)", "scale_free", (10, 25, 50, 100))]


def _mean(recs, method, metric, b):
    rs = [r for r in recs if r["method"] == method]
    return float(np.mean([r[metric][min(b, len(r[metric])) - 1] for r in rs])) if rs else float("nan"), len(rs)


def _rank(recs, a, b, budget, metric):
    """Mean rank (1 = best, ties shared) of method a against method b over shared (task, seed)."""
    by = {}
    for r in recs:
        if r["method"] in (a, b):
            by.setdefault((r["task"], r["seed"]), {})[r["method"]] = r[metric][min(budget, len(r[metric])) - 1]
    ra = [1.0 if v[a] < v[b] else 2.0 if v[a] > v[b] else 1.5 for v in by.values() if len(v) == 2]
    return float(np.mean(ra)) if ra else float("nan")


def main(root: str, icee_methods: tuple[str, ...] = ("icee-greedy",)) -> str:
    out = ["| suite | ICEE method | budgets | ICEE | GP-EI | ICEE / GP-EI | random | ICEE / random "
           "| mean rank ICEE vs GP-EI (last budget) |", "|---|---|---|---|---|---|---|---|---|"]
    for folder, label, metric, budgets in SUITES:
        p = Path(root) / folder
        if not any((p / name).is_file() for name in RUN_FILES):
            continue
        recs = [r for r in read_records(p) if r.get("status") == "ok"]
        # paired: only the (task, seed) runs that GP-EI, random and every listed ICEE method finished
        have = {}
        for r in recs:
            have.setdefault((r["task"], r["seed"]), set()).add(r["method"])
        need = {"gp-ei", "random"} | {m for m in icee_methods if any(m in v for v in have.values())}
        keep = {k for k, v in have.items() if need <= v}
        recs = [r for r in recs if (r["task"], r["seed"]) in keep]
        gp = [_mean(recs, "gp-ei", metric, b)[0] for b in budgets]
        rnd = [_mean(recs, "random", metric, b)[0] for b in budgets]
        f = lambda v: " / ".join(f"{x:.4f}" for x in v)
        for m in icee_methods:
            ic = [_mean(recs, m, metric, b)[0] for b in budgets]
            if all(np.isnan(ic)):
                continue
            ratio = lambda ref: " / ".join(f"{a / b:.2f}" if b > 0 else "-" for a, b in zip(ic, ref))
            out.append(f"| {label} ({len(keep)} runs) | {m} | {'/'.join(map(str, budgets))} | {f(ic)} | {f(gp)} | {ratio(gp)} | {f(rnd)} | "
                       f"{ratio(rnd)} | {_rank(recs, m, 'gp-ei', budgets[-1], metric):.2f} |")
    return "\n".join(out) + "\n"


def oracle_table(root: str, budgets=(10, 25, 50), icee_methods: tuple[str, ...] = ("icee-greedy", "icee-greedy-pi")) -> str:
    """ICEE's two heads against the exact-posterior oracles (true hyperparameters) and GP-EI."""
    out = ["| d | method | " + " | ".join(f"@{b}" for b in budgets) + " |", "|---|---|" + "---|" * len(budgets)]
    for d in (2, 4, 6, 8):
        p = Path(root) / f"gp-prior-d{d}"
        if not any((p / name).is_file() for name in RUN_FILES):
            continue
        recs = [r for r in read_records(p) if r.get("status") == "ok"]
        rows = {m: [_mean(recs, m, "regret", b)[0] for b in budgets]
                for m in (*icee_methods, "gp-ei", "oracle-pi", "oracle-ei", "oracle-ucb")}
        rows = {m: v for m, v in rows.items() if not all(np.isnan(v))}
        best = [min(rows[m][k] for m in ("oracle-pi", "oracle-ei", "oracle-ucb")) for k in range(len(budgets))]
        for m, v in rows.items():
            out.append(f"| {d} | {m} | " + " | ".join(f"{x:.4f}" for x in v) + " |")
        out.append(f"| {d} | {icee_methods[0]} / best oracle | " + " | ".join(f"{a / b:.2f}" if b > 0 else "-"
                                                                      for a, b in zip(rows[icee_methods[0]], best)) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    names = tuple(sys.argv[2:]) or ("icee-greedy",)
    print(main(sys.argv[1], names))
    print(oracle_table(sys.argv[1], icee_methods=names if len(sys.argv) > 2 else ("icee-greedy", "icee-greedy-pi")))
