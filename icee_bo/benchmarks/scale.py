"""Scale study: decision time per step against N (candidates) and t (history length)."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["time_decisions", "decision_breakdown", "growth_exponent"]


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


def decision_breakdown(optimizer, n: int, t: int, d: int = 2, repeats: int = 5, seed: int = 0) -> dict:
    """Median seconds of the three parts of one ICEE decision: history encoding, candidate path
    (cross-attention and head over all N candidates) and selection (finite check and top-1).

    Args:
        optimizer: an :class:`~icee_bo.Optimizer`.
    """
    import torch

    from icee_bo.decision import choose, intra_op_threads

    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y = np.sin(6 * X).sum(1)
    index = rng.choice(n, size=t, replace=False)
    state = optimizer.prepare(X)
    m = optimizer.model
    idx = torch.as_tensor(index).view(1, -1)
    xh = state.x[:, idx[0]]
    yh = torch.as_tensor(y[index]).view(1, -1)
    valid = torch.ones(1, t, dtype=torch.bool)
    excluded = torch.zeros(1, n, dtype=torch.bool)
    excluded[0, idx[0]] = True
    gen = torch.Generator().manual_seed(0)
    out = {"encode": [], "candidates": [], "select": []}
    with intra_op_threads(state.threads), torch.inference_mode():
        for _ in range(repeats + 1):
            t0 = time.perf_counter()
            memory, key_mask = m.encode_history(xh, yh, valid, state.d)
            t1 = time.perf_counter()
            scores = torch.cat([m.log_policy(m.score(state.q[:, s:s + state.chunk], state.x[:, s:s + state.chunk], memory,
                                                     key_mask, xh, state.d), state.acquisition)
                                for s in range(0, n, state.chunk)], 1)
            t2 = time.perf_counter()
            choose(scores, excluded, "greedy", gen)
            t3 = time.perf_counter()
            for k, v in zip(out, (t1 - t0, t2 - t1, t3 - t2)):
                out[k].append(v)
    return {k: float(np.median(v[1:])) for k, v in out.items()}


def growth_exponent(xs, ys) -> float:
    """Slope of log(time) against log(size): time ~ size^slope."""
    return float(np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)[0])
