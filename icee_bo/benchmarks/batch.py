"""Batch proposals against sequential ones: regret per round and per evaluation.

Each scheme runs a :class:`~icee_bo.Campaign` on the same tasks and first point: every
round asks for q points and tells all q values back.
"""

from __future__ import annotations

import numpy as np

from icee_bo.benchmarks.runner import initial_indices, regret_curves
from icee_bo.benchmarks.suites import make_task

__all__ = ["batch_study"]


def batch_study(specs: list[dict], qs=(1, 4, 16), schemes=("fantasy", "sample"), evaluations: int = 64,
                seeds=(0,), model: str | None = None, mode: str = "greedy") -> list[dict]:
    """Run every (task, seed, q, scheme) for ``evaluations`` evaluations.

    Returns:
        Records with ``regret`` (per evaluation) and ``round_regret`` (after each round).
    """
    from icee_bo.campaign import Campaign
    from icee_bo.optimizer import Optimizer

    base = Optimizer(model=model, mode=mode)
    out = []
    for spec in specs:
        for seed in seeds:
            task = make_task(spec)
            first = initial_indices(task.name, len(task.X), seed)
            for q in qs:
                for scheme in schemes if q > 1 else schemes[:1]:
                    opt = Optimizer(model=base.model, mode=mode, batch=scheme)
                    camp = Campaign(task.X, seed=seed, optimizer=opt, log=None)
                    camp.tell(first[0], float(task.values[first[0]]))
                    rounds = []
                    while len(camp.history) < evaluations:
                        batch = camp.ask(min(q, evaluations - len(camp.history)))
                        for i in batch:
                            camp.tell(i, float(task.values[i]))
                        rounds.append(len(camp.history))
                    idx = np.array([h["index"] for h in camp.history])
                    reg = regret_curves(task.values, idx)[0]
                    out.append({"task": task.name, "seed": seed, "q": q, "scheme": scheme if q > 1 else "sequential",
                                "regret": reg.tolist(), "round_regret": [float(reg[r - 1]) for r in rounds]})
    return out
