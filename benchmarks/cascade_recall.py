"""Top-K recall of the cascade's first stage along the exact path's own trajectories (issue 11).

At every decision of a greedy ICEE run on the exact path (the full model scores every candidate),
the first stage also ranks the candidates; recall@K is the fraction of decisions whose full-model
argmax is among the first stage's K best (evaluated candidates excluded from both).

    python benchmarks/cascade_recall.py --suite gp-prior --dims 2 --tasks 10 --n 1024 \
        --out benchmarks/results/v3/cascade-recall-d2.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from icee_bo import Optimizer
from icee_bo.benchmarks import build_tasks, make_task
from icee_bo.benchmarks.runner import initial_indices
from icee_bo.candidates import to_unit_cube

KS = (16, 32, 64, 128, 256, 512, 1024, 2048)


def recall_run(opt: Optimizer, task, seed: int, budget: int) -> dict:
    """First-stage ranks of the full model's choices along one exact-path run."""
    X = to_unit_cube(task.X)
    cat = np.zeros(X.shape[1], dtype=bool)
    cat[list(task.categorical)] = True
    state = opt.prepare(X, cat if cat.any() else None)  # exact path: every candidate scored by the full model
    rng = np.random.default_rng([seed, 99])
    index = list(initial_indices(task.design_key or task.name, len(X), seed, 1))
    y = [task.observe(index[0], rng)]
    ranks = []
    for _ in range(budget - 1):
        idx = torch.tensor([index])
        yt = torch.tensor([y], dtype=torch.float64)
        full = state.log_scores(idx, yt)[0].clone()
        first = state.first_stage_log_scores(idx, yt)[0].clone()
        full[idx[0]] = -math.inf
        first[idx[0]] = -math.inf
        a = int(full.argmax())
        ranks.append(int((first > first[a]).sum()))  # 0 = the first stage's own top choice
        index.append(a)
        y.append(task.observe(a, rng))
    return {"task": task.name, "seed": seed, "ranks": ranks}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", default="gp-prior")
    p.add_argument("--dims", type=int, nargs="+", default=[2])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--tasks", type=int, default=10)
    p.add_argument("--datasets", nargs="+", default=None)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--budget", type=int, default=50)
    p.add_argument("--model", default=None)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    opt = Optimizer(a.model, shortlist=None)
    specs = build_tasks(a.suite, dims=a.dims, n=a.n, count=a.tasks, datasets=a.datasets)
    runs = []
    for spec in specs:
        task = make_task(spec)
        for seed in a.seeds:
            runs.append(recall_run(opt, task, seed, min(a.budget, len(task.X))))
    ranks = np.concatenate([r["ranks"] for r in runs])
    recall = {k: float((ranks < k).mean()) for k in KS}
    print(f"{a.suite} dims={a.dims} n={a.n}: {len(ranks)} decisions; recall@K " +
          ", ".join(f"{k}: {v:.3f}" for k, v in recall.items()))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"args": vars(a), "recall": recall, "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
