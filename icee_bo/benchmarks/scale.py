"""Scale study: decision time per step against N (candidates) and t (history length)."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["time_decisions", "growth_exponent"]


def time_decisions(method, n: int, t: int, d: int = 2, repeats: int = 5, seed: int = 0) -> float:
    """Median seconds of one ``propose`` call with ``t`` evaluated points out of ``n``.

    Candidate preparation (done once per campaign) is not included.
    """
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y_all = np.sin(6 * X).sum(1) + 0.1 * rng.standard_normal(n)
    index = rng.choice(n, size=t, replace=False)
    excluded = np.zeros(n, dtype=bool)
    excluded[index] = True
    state = method.prepare(X)
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        method.propose(state, index, y_all[index], excluded, 1, rng)
        times.append(time.perf_counter() - t0)
    return float(np.median(times[1:]))  # the first call warms up


def growth_exponent(xs, ys) -> float:
    """Slope of log(time) against log(size): time ~ size^slope."""
    return float(np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)[0])
