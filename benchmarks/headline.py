"""The v2 headline table: ICEE (greedy, default acquisition) against GP-EI, with ratios, per suite.

    python benchmarks/headline.py benchmarks/results/v2 > benchmarks/results/v2/headline.md
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks import read_records

SUITES = [("gp-prior-d2", "GP prior d=2, 50 functions", "regret", (10, 25, 50)),
          ("gp-prior-d4", "GP prior d=4, 30 functions", "regret", (10, 25, 50)),
          ("gp-prior-d6", "GP prior d=6, 30 functions", "regret", (10, 25, 50)),
          ("gp-prior-d8", "GP prior d=8, 30 functions", "regret", (10, 25, 50)),
          ("synthetic-all-dims", "27 BoTorch tasks x 5 seeds", "regret", (10, 25, 50)),
          ("hpobench", "HPOBench MLP, 8 x 5 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("fcnet", "FCNet, 4 x 5 (scale-free)", "scale_free", (10, 25, 50, 100)),
          ("nasbench201", "NAS-Bench-201, 3 x 5 (scale-free)", "scale_free", (10, 25, 50, 100))]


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


def main(root: str) -> str:
    out = ["| suite | budgets | ICEE | GP-EI | ICEE / GP-EI | random | mean rank ICEE vs GP-EI (last budget) |",
           "|---|---|---|---|---|---|---|"]
    for folder, label, metric, budgets in SUITES:
        p = Path(root) / folder
        if not (p / "runs.jsonl").is_file():
            continue
        recs = [r for r in read_records(p) if r.get("status") == "ok"]
        ic = [_mean(recs, "icee-greedy", metric, b)[0] for b in budgets]
        gp = [_mean(recs, "gp-ei", metric, b)[0] for b in budgets]
        rnd = [_mean(recs, "random", metric, b)[0] for b in budgets]
        f = lambda v: " / ".join(f"{x:.4f}" for x in v)
        ratio = " / ".join(f"{a / b:.2f}" if b > 0 else "-" for a, b in zip(ic, gp))
        out.append(f"| {label} | {'/'.join(map(str, budgets))} | {f(ic)} | {f(gp)} | {ratio} | {f(rnd)} | "
                   f"{_rank(recs, 'icee-greedy', 'gp-ei', budgets[-1], metric):.2f} |")
    return "\n".join(out) + "\n"


def oracle_table(root: str, budgets=(10, 25, 50)) -> str:
    """ICEE's two heads against the exact-posterior oracles (true hyperparameters) and GP-EI."""
    out = ["| d | method | " + " | ".join(f"@{b}" for b in budgets) + " |", "|---|---|" + "---|" * len(budgets)]
    for d in (2, 4, 6, 8):
        p = Path(root) / f"gp-prior-d{d}"
        if not (p / "runs.jsonl").is_file():
            continue
        recs = [r for r in read_records(p) if r.get("status") == "ok"]
        rows = {m: [_mean(recs, m, "regret", b)[0] for b in budgets]
                for m in ("icee-greedy", "icee-greedy-pi", "gp-ei", "oracle-pi", "oracle-ei", "oracle-ucb")}
        best = [min(rows[m][k] for m in ("oracle-pi", "oracle-ei", "oracle-ucb")) for k in range(len(budgets))]
        for m, v in rows.items():
            out.append(f"| {d} | {m} | " + " | ".join(f"{x:.4f}" for x in v) + " |")
        out.append(f"| {d} | ICEE / best oracle | " + " | ".join(f"{a / b:.2f}" if b > 0 else "-"
                                                             for a, b in zip(rows["icee-greedy"], best)) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(main(sys.argv[1]))
    print(oracle_table(sys.argv[1]))
