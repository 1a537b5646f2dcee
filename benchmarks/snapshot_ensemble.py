"""Experiment (issue 18): the shipped default's PI route deciding by a mixture of two snapshots of its run.

The v10 run's later snapshots decide better in-prior (step 38,833: 0.65 / 0.57 / 0.86 of the shipped step
18,405's regret on gp-d8) and worse on noisy tables (2.17x at 50 evaluations on noisy HPOBench's full form), and
the average of three snapshots' weights was no better than the shipped one. Here the PI route's policy is the
mixture ``(p_18405(a | c=1, H) + p_K(a | c=1, H)) / 2`` of the shipped step's and a later step's policies (each a
softmax over the unevaluated candidates), so each snapshot's confident choices count where the other is unsure.
It costs a second forward pass on that route. Every other route is the shipped default's.

Runs go to ``benchmarks/results/scoreboard/experiments/mix-<step>/<suite>.json``; the table compares them with the
committed default, GP-EI and TPE runs of the same tasks and seeds (the scoreboard's quick form).

    python benchmarks/snapshot_ensemble.py run --suite sklearn-grids --step 38833 --budget 100 --seeds 0 1 2 3 4
    python benchmarks/snapshot_ensemble.py table --step 38833
"""

from __future__ import annotations

import math

import torch

from experiment_runs import ROOT, cli
from icee_bo import Optimizer

SNAPSHOTS = ROOT.parents[2] / "models" / "ablation"


class MixtureOptimizer(Optimizer):
    """The shipped default whose PI route mixes its policy with that of the v10 run's snapshot at ``step``."""

    def __init__(self, step: int):
        super().__init__()
        self.other = Optimizer(model=str(SNAPSHOTS / f"v10-step{step}"), acquisition="pi")

    def prepare(self, X, cat=None):
        state = super().prepare(X, cat)
        state.mix = self.other.prepare(X, cat) if state.acquisition == "pi" else None
        return state

    def log_scores(self, state, index, y):
        own = super().log_scores(state, index, y)
        if state.mix is None:
            return own
        other = self.other.log_scores(state.mix, index, y)
        free = torch.ones_like(own, dtype=torch.bool)
        free[torch.as_tensor(index, dtype=torch.long)] = False
        norm = lambda s: torch.log_softmax(s.masked_fill(~free, -math.inf), -1)
        return torch.logaddexp(norm(own), norm(other)).masked_fill(~free, -math.inf)


if __name__ == "__main__":
    cli(__doc__, "step", 38833, MixtureOptimizer, "mix", "mix")
