"""Experiment (issue 18 item 5): the shipped default deciding by the argmax over a fresh uniform
random subset of K unevaluated candidates at every step, instead of over the whole pool.

The models were trained on pools of 128-320 candidates; the tables have 15,625-62,208. The
question is whether the greedy argmax over a pool far larger than the training range explores
too much late (the best of many noisy scores is an outlier). Runs go to
``benchmarks/results/scoreboard/experiments/pool-K/<suite>.json``; the table compares them with
the committed default, GP-EI and TPE runs of the same tasks and seeds.

    python benchmarks/pool_subsample.py run --suite hpobench --k 256 --budget 100 --seeds 0 1 2 3 4
    python benchmarks/pool_subsample.py table --k 256
"""

from __future__ import annotations

import numpy as np
import torch

from experiment_runs import cli
from icee_bo import Optimizer


class SubsetOptimizer(Optimizer):
    """The shipped default, deciding among a fresh random ``k``-subset of the unevaluated pool."""

    def __init__(self, k: int):
        super().__init__()
        self.k = k

    def propose(self, state, history, q, rng):
        free = np.flatnonzero(~history.excluded)
        if len(free) <= self.k or q != 1 or len(history.pending):
            return super().propose(state, history, q, rng)
        sub = torch.as_tensor(np.sort(rng.choice(free, size=self.k, replace=False)))
        m = state.model
        xh = state.x[:, torch.as_tensor(history.index)]
        y = torch.as_tensor(history.y, dtype=torch.float64).view(1, -1)
        with torch.inference_mode():
            mem, km = m.encode_history(xh, y, torch.ones_like(y, dtype=torch.bool), state.d, state.cat)
            logits = m.score(state.q[:, sub], state.x[:, sub], mem, km, xh, state.d, state.cat)
            s = m.log_policy(logits, state.acquisition)[0]
        return np.array([int(sub[int(torch.argmax(s))])])


if __name__ == "__main__":
    cli(__doc__, "k", 256, SubsetOptimizer, "pool", "pool")
