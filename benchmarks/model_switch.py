"""Experiment (issue 18, stop 32): the shipped default's PI route handing its late decisions to another snapshot.

The v10 route's later snapshots and continuations trade early for late decisions against the shipped step 18,405:
v16 step 6,428 (``configs/long/v16-basins-tables.toml``) has 1.55x its regret at 10 evaluations on the 3-8-D test
functions' fresh seeds and 1.83x on the relabelled grids' fresh seeds, but 0.80x and 0.63x at 50 and 100
(``benchmarks/results/scoreboard/v16-basins-tables.md``). From ``--start`` evaluations on, this default decides by
``LATE_MODEL``'s PI policy (an environment variable, a checkpoint folder relative to the repository root;
default ``models/ablation/v16-step6428``) wherever it would have used the v10 route; every other route (2-D, v3's) and every
earlier decision is the shipped default's.

Runs go to ``benchmarks/results/scoreboard/experiments/late-model-<start>/<suite>.json``; the table compares them
with the committed default, GP-EI and TPE runs of the same tasks and seeds.

    python benchmarks/model_switch.py run --suite synthetic --start 25 --budget 50 --seeds 0 1 2 3 4
    python benchmarks/model_switch.py table --start 25
"""

from __future__ import annotations

import os
from pathlib import Path

from experiment_runs import cli
from icee_bo import Optimizer
from icee_bo.checkpoints import load_model
from icee_bo.decision import CandidateScorer

# the snapshot that decides late (a path relative to the repository root)
LATE_MODEL = Path(__file__).resolve().parents[1] / os.environ.get("LATE_MODEL", "models/ablation/v16-step6428")


class LateModelOptimizer(Optimizer):
    """The shipped default, whose v10 route scores by ``LATE_MODEL``'s PI policy from ``start`` evaluations on."""

    def __init__(self, start: int):
        super().__init__()
        self.start = start
        self.late = load_model(LATE_MODEL)
        self.v10 = self.models[[r.model for r in self.routes].index("v10")]
        self._late: tuple | None = None  # (the campaign's state, its candidates embedded by the late model)

    def log_scores(self, state, index, y):
        if state.model is not self.v10 or len(index) < self.start:
            return super().log_scores(state, index, y)
        if self._late is None or self._late[0] is not state:  # one campaign at a time
            self._late = (state, CandidateScorer(self.late, state.x, state.d, acquisition="pi", threads=state.threads))
        return super().log_scores(self._late[1], index, y)


if __name__ == "__main__":
    cli(__doc__, "start", 25, LateModelOptimizer, "late-model", "late model")
