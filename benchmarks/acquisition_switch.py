"""Experiment (issue 18 item 5): the shipped default's PI route deciding by its model's EI head late.

The default routes numeric 3-8-D sets (and tables whose categorical columns have at most 3 levels) to v10's PI
policy, the paper's, whose late decisions fall behind GP-EI's and TPE's (gp-d4 at 50 evaluations 1.92x GP-EI's
regret; the grids at 100 3.08x; HPOBench at 100 1.98x). The same model has a learned EI head (a log-EI
regression trained on every candidate). PI rewards any improvement however small, EI weighs it by its size, so
a policy that keeps proposing far-off points with a small chance of a small gain should contract under EI. From
``--start`` evaluations on, this default decides by the EI head wherever it would have used the PI policy; every
other route (2-D, v3's) and every earlier decision is the shipped default's.

Runs go to ``benchmarks/results/scoreboard/experiments/switch-<start>/<suite>.json``; the table compares them
with the committed default, GP-EI and TPE runs of the same tasks and seeds (the scoreboard's quick form).

    python benchmarks/acquisition_switch.py run --suite sklearn-grids --start 25 --budget 100 --seeds 0 1 2 3 4
    python benchmarks/acquisition_switch.py table --start 25
"""

from __future__ import annotations

from experiment_runs import cli
from icee_bo import Optimizer


class SwitchOptimizer(Optimizer):
    """The shipped default, whose PI route ranks by its model's EI head from ``start`` evaluations on."""

    def __init__(self, start: int):
        super().__init__()
        self.start = start

    def log_scores(self, state, index, y):
        if state.acquisition != "pi" or len(index) < self.start:
            return super().log_scores(state, index, y)
        state.acquisition = "ei"  # the scorer reads it per call; put back so the state stays the campaign's
        try:
            return super().log_scores(state, index, y)
        finally:
            state.acquisition = "pi"


if __name__ == "__main__":
    cli(__doc__, "start", 25, SwitchOptimizer, "switch", "switch")
