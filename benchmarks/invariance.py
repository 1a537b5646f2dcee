"""Relative change of each method's mean regret between the gp-prior d=2 functions and their log / power copies.

    python benchmarks/invariance.py benchmarks/results/v2/gp-prior-d2 benchmarks/results/v2/gp-prior-d2-log \
        benchmarks/results/v2/gp-prior-d2-power

The copies are the first functions of the plain suite (same first points), observed through increasing
maps; regret is measured on the original values, so a method invariant to monotone transforms gives
the same numbers.
"""

from __future__ import annotations

import sys

import numpy as np

from icee_bo.benchmarks import read_records


def table(folders: list[str], budgets=(10, 25, 50)) -> str:
    base, *copies = folders
    recs = {f: [r for r in read_records(f) if r.get("status") == "ok"] for f in folders}
    ks = {r["spec"]["k"] for f in copies for r in recs[f]}
    lines = ["| method | variant | " + " | ".join(f"regret@{b}" for b in budgets) + " | "
             + " | ".join(f"change@{b}" for b in budgets) + " |", "|---|---|" + "---|" * (2 * len(budgets))]
    methods = sorted({r["method"] for f in copies for r in recs[f]})
    for m in methods:
        def mean(f):
            rs = [r for r in recs[f] if r["method"] == m and r["spec"]["k"] in ks]
            return [float(np.mean([r["regret"][b - 1] for r in rs])) for b in budgets], len(rs)
        b0, n0 = mean(base)
        lines.append(f"| {m} | in ({n0}) | " + " | ".join(f"{v:.4f}" for v in b0) + " |" + " |" * len(budgets))
        for f in copies:
            v, n = mean(f)
            ch = [f"{(a - b) / b:+.0%}" if b > 0 else "-" for a, b in zip(v, b0)]
            lines.append(f"| {m} | {f.rstrip('/').split('-')[-1]} ({n}) | " + " | ".join(f"{x:.4f}" for x in v) + " | "
                         + " | ".join(ch) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(sys.argv[1:]))
