"""Per task of one scoreboard suite: each method's mean regret at every budget, from the committed runs.

    python benchmarks/per_task.py --suite sklearn-grids default=default:default v11=models/v11-v3-inside:pi

Regret is the scoreboard's scale-free one (the fraction of the pool strictly better than the best found), averaged
over the seeds every listed configuration and peer (GP-EI, TPE, random) finished on the task. ICEE configurations
are LABEL=MODEL:ACQUISITION (MODEL ``default``: the shipped ``Optimizer()``; ACQUISITION ``default``: the model's).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import PEERS, SCOREBOARD, icee_method, paired_runs, parse_config, suite_records


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", type=parse_config, help="LABEL=MODEL:ACQUISITION")
    p.add_argument("--suite", required=True, choices=[e.name for e in SCOREBOARD])
    p.add_argument("--full", action="store_true", help="every seed (default: the quick form)")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    a = p.parse_args(argv)
    entry = next(e for e in SCOREBOARD if e.name == a.suite)
    recs = suite_records(Path(a.root), entry, not a.full)
    budgets = entry.report_budgets()
    columns, runs = [], []
    for label, model, acq in a.configs:
        method = icee_method(acq)
        pairs = paired_runs(recs, [method, *PEERS], model_identity(model), method)
        columns.append(label)
        runs.append({k: v[method] for k, v in pairs.items()})
    peers = paired_runs(recs, list(PEERS), None, "")
    columns += ["GP-EI", "TPE", "random"]
    runs += [{k: v[m] for k, v in peers.items()} for m in PEERS]
    keys = set.intersection(*(set(r) for r in runs))
    print(f"{a.suite}: mean regret at {' / '.join(map(str, budgets))} over the seeds all columns share\n")
    print("| task | seeds | " + " | ".join(columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for task in sorted({k[0] for k in keys}):
        mine = sorted(k for k in keys if k[0] == task)
        cells = []
        for r in runs:
            curves = [r[k]["scale_free"] for k in mine]
            cells.append(" / ".join(f"{np.mean([c[min(b, len(c)) - 1] for c in curves]):.4f}" for b in budgets))
        print(f"| {task} | {len(mine)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
