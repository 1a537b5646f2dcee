"""In-prior check (issue 18): the shipped default's regret over the best exact-posterior oracle's.

    python benchmarks/oracle_ratio.py > benchmarks/results/scoreboard/oracle.md

The default's runs are the scoreboard's (benchmarks/results/scoreboard/gp-d*), the oracles' (true
GP hyperparameters: oracle-pi, oracle-ei, oracle-ucb) the committed v3 folders' on the same tasks,
seeds and first points. Mean normalised regret; the best oracle per budget.
"""

from __future__ import annotations

import numpy as np

from icee_bo.benchmarks.runner import model_identity, read_records

ORACLES = ("oracle-pi", "oracle-ei", "oracle-ucb")


def main() -> str:
    ident = model_identity(None)
    out = ["| d | runs | default @10 / @25 / @50 | best oracle @10 / @25 / @50 | default / best oracle |", "|---|---|---|---|---|"]
    for d in (2, 4, 8):
        mine = {(r["task"], r["seed"]): r for r in read_records(f"benchmarks/results/scoreboard/gp-d{d}")
                if r["method"] == "icee-greedy" and r.get("model") == ident and r["status"] == "ok"}
        orc = {}
        for r in read_records(f"benchmarks/results/v3/gp-prior-d{d}"):
            if r["method"] in ORACLES and r["status"] == "ok":
                orc.setdefault((r["task"], r["seed"]), {})[r["method"]] = r
        keys = [k for k in mine if k in orc and len(orc[k]) == len(ORACLES)]
        bud = (10, 25, 50)
        a = [np.mean([mine[k]["regret"][b - 1] for k in keys]) for b in bud]
        best = [min(np.mean([orc[k][o]["regret"][b - 1] for k in keys]) for o in ORACLES) for b in bud]
        f = lambda v: " / ".join(f"{x:.4f}" for x in v)
        out.append(f"| {d} | {len(keys)} | {f(a)} | {f(best)} | " + " / ".join(f"{x / y:.2f}" if y > 0 else "-" for x, y in zip(a, best)) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(main())
