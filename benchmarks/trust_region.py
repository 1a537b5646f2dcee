"""Experiment (issue 18 item 5): the shipped default deciding inside a TuRBO-style trust region late.

From ``--start`` evaluations on, the argmax of the default's scores is taken only over the unevaluated candidates
inside a box of side ``L`` centred at the incumbent (L-infinity distance over the numeric columns; a categorical
column whose level differs from the incumbent's counts as distance 1, so it lies outside every box of side < 2).
``L`` follows TuRBO's rule (Eriksson et al., 2019), replayed from the history so the proposer stays stateless:
it starts at 0.8, doubles (at most 1.6) after 3 improvements in a row, halves after ``max(4, d)`` failures in a
row, and restarts at 0.8 below 0.5^7. An improvement is a value below the incumbent by more than 1e-3 of its
magnitude. Where fewer than 8 candidates lie inside, the 8 nearest are used. The question is whether ICEE's
late losses on tables and functions (its proposals move away from the incumbent, TPE's contract:
``late-exploration.md``) close when its late decisions are kept local, without losing what it gains early.

Runs go to ``benchmarks/results/scoreboard/experiments/tr-<start>/<suite>.json``; the table compares them with the
committed default, GP-EI and TPE runs of the same tasks and seeds (the scoreboard's quick form).

    python benchmarks/trust_region.py run --suite sklearn-grids --start 10 --budget 100 --seeds 0 1 2 3 4
    python benchmarks/trust_region.py table --start 10
"""

from __future__ import annotations

import numpy as np
import torch

from experiment_runs import cli
from icee_bo import Optimizer
from icee_bo.decision import choose

L_INIT, L_MAX, L_MIN, SUCC_TOL, K_MIN = 0.8, 1.6, 0.5**7, 3, 8


def box_side(y: np.ndarray, start: int, d: int) -> float:
    """TuRBO's box side after the values ``y`` (in evaluation order), the region opened at evaluation ``start``."""
    fail_tol = max(4, d)
    side, succ, fail = L_INIT, 0, 0
    best = float(np.min(y[:start]))
    for v in y[start:]:
        if v < best - 1e-3 * abs(best):
            succ, fail = succ + 1, 0
        else:
            succ, fail = 0, fail + 1
        best = min(best, float(v))
        if succ == SUCC_TOL:
            side, succ = min(2 * side, L_MAX), 0
        elif fail == fail_tol:
            side, fail = side / 2, 0
        if side < L_MIN:
            side = L_INIT
    return side


def distance_to(X: np.ndarray, cat: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """``(N,)`` L-infinity distance over numeric columns, plus 1 per categorical column whose level differs."""
    num = np.abs(X[:, ~cat] - x0[~cat]).max(1) if (~cat).any() else np.zeros(len(X))
    return num + (X[:, cat] != x0[cat]).sum(1)


class TrustRegionOptimizer(Optimizer):
    """The shipped default, deciding inside a trust region around the incumbent from ``start`` evaluations on."""

    def __init__(self, start: int):
        super().__init__()
        self.start = start

    def prepare(self, X, cat=None):
        state = super().prepare(X, cat)
        state.tr_x = np.asarray(X, dtype=np.float64)
        state.tr_cat = np.zeros(state.tr_x.shape[1], bool) if cat is None else np.asarray(cat, dtype=bool)
        return state

    def propose(self, state, history, q, rng):
        t = len(history.index)
        if t < self.start or q != 1 or len(history.pending):
            return super().propose(state, history, q, rng)
        y = np.asarray(history.y, dtype=np.float64)
        side = box_side(y, self.start, state.tr_x.shape[1])
        dist = distance_to(state.tr_x, state.tr_cat, state.tr_x[history.index[int(np.argmin(y))]])
        free = ~history.excluded
        inside = free & (dist <= side / 2)
        if inside.sum() < K_MIN:
            order = np.argsort(np.where(free, dist, np.inf), kind="stable")
            inside = np.zeros_like(free)
            inside[order[: min(K_MIN, int(free.sum()))]] = True
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        excl = torch.as_tensor(~inside).view(1, -1)
        scores = self.log_scores(state, history.index, history.y).view(1, -1)
        return choose(scores, excl, self.mode, gen, 1)[0].cpu().numpy()


if __name__ == "__main__":
    cli(__doc__, "start", 10, TrustRegionOptimizer, "tr", "TR")
