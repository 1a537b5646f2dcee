"""Paired comparison of the models in one ``runs.jsonl``, run by run, for runs outside the scoreboard's seeds.

``benchmarks/paired_compare.py`` reads the scoreboard's own tasks and seeds; this reads any runs file (for
example ``experiments/fresh-seeds/hpobench-noisy/runs.jsonl``, noisy HPOBench on seeds the scoreboard never used)
and pairs each model's runs with the reference model's by (task, seed). Per budget: the geometric mean over
pairs of regret / reference regret (each floored at half a candidate, as the scoreboard does), its 95% interval
(normal, on the logs) and wins-losses, then each model's mean regret.

    python benchmarks/paired_runs_file.py benchmarks/results/scoreboard/experiments/fresh-seeds/hpobench-noisy/runs.jsonl \\
        --reference icee_bo/shipped/v10 --models models/ablation/v10-step23975 models/ablation/v10-step40842
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from icee_bo.benchmarks.runner import model_identity


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="a runs.jsonl")
    ap.add_argument("--reference", required=True, help="model folder the others are paired against")
    ap.add_argument("--models", nargs="+", required=True, help="model folders")
    ap.add_argument("--budgets", nargs="+", type=int, default=[10, 25, 50, 100])
    args = ap.parse_args()
    by = defaultdict(dict)
    with open(args.runs) as fh:
        for line in fh:
            r = json.loads(line)
            if r.get("status") == "ok" and r.get("model"):
                by[r["model"]][(r["task"], r["seed"])] = r
    ref = by[model_identity(args.reference)]
    print(f"| model | runs | {' | '.join(f'@ {b}' for b in args.budgets)} | mean regret |")
    print("|---|---|" + "---|" * len(args.budgets) + "---|")
    for name in [args.reference] + args.models:
        mine = by[model_identity(name)]
        keys = sorted(set(mine) & set(ref))
        cells = []
        for b in args.budgets:
            logs = np.array([np.log(max(mine[k]["scale_free"][b - 1], 0.5 / mine[k]["n"])
                                    / max(ref[k]["scale_free"][b - 1], 0.5 / ref[k]["n"])) for k in keys])
            half = 1.96 * logs.std(ddof=1) / np.sqrt(len(logs)) if len(logs) > 1 else float("nan")
            cells.append(f"{np.exp(logs.mean()):.2f} [{np.exp(logs.mean() - half):.2f}, {np.exp(logs.mean() + half):.2f}] "
                         f"{int((logs < 0).sum())}-{int((logs > 0).sum())}")
        means = " / ".join(f"{np.mean([mine[k]['scale_free'][b - 1] for k in keys]):.4f}" for b in args.budgets)
        print(f"| {name} | {len(keys)} | {' | '.join(cells)} | {means} |")


if __name__ == "__main__":
    main()
