"""Scale study: decision time per step against N (candidates) and t (history length)."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["time_decisions", "decision_breakdown", "growth_exponent", "campaign_decision_time", "optuna_ask_time",
           "OPTUNA_SAMPLERS"]

OPTUNA_SAMPLERS = ("tpe", "icee")  # Optuna's default sampler, and ICEE through Optuna


def time_decisions(method, n: int, t: int, d: int = 2, repeats: int = 5, seed: int = 0) -> float:
    """Median seconds of one ``propose`` call with ``t`` evaluated points out of ``n``.

    Candidate preparation (done once per campaign) is not included.
    """
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y_all = np.sin(6 * X).sum(1) + 0.1 * rng.standard_normal(n)
    index = rng.choice(n, size=t, replace=False)
    from icee_bo.core.proposer import History

    history = History.of(index, y_all[index], n)
    state = method.prepare(X)
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        method.propose(state, history, 1, rng)
        times.append(time.perf_counter() - t0)
    return float(np.median(times[1:]))  # the first call warms up


def decision_breakdown(optimizer, n: int, t: int, d: int = 2, repeats: int = 5, seed: int = 0) -> dict:
    """Median seconds of the three parts of one ICEE decision: history encoding, candidate path
    (cross-attention and head over all N candidates) and selection (finite check and top-1).

    Args:
        optimizer: an :class:`~icee_bo.Optimizer`.
    """
    import torch

    from icee_bo.decision import choose

    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y = np.sin(6 * X).sum(1)
    index = torch.as_tensor(rng.choice(n, size=t, replace=False)).view(1, -1)
    state = optimizer.prepare(X)
    yh = torch.as_tensor(y[index.numpy()])
    excluded = torch.zeros(1, n, dtype=torch.bool)
    excluded[0, index[0]] = True
    gen = torch.Generator().manual_seed(0)
    out: dict = {}
    for _ in range(repeats + 1):
        parts: dict = {}
        scores = state.log_scores(index, yh, timings=parts)  # the decision routine itself, timed inside
        t0 = time.perf_counter()
        choose(scores, excluded, "greedy", gen)
        parts["select"] = time.perf_counter() - t0
        for k, v in parts.items():  # encode, [screen (cascade),] candidates, select
            out.setdefault(k, []).append(v)
    return {k: float(np.median(v[1:])) for k, v in out.items()}


def campaign_decision_time(method, n: int, steps: int = 100, d: int = 2, seed: int = 0) -> dict:
    """Total and median decision seconds of one ``steps``-evaluation campaign over ``n`` random
    candidates (a cheap quadratic objective; preparation of the candidates counted separately)."""
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    f = ((X - 0.3) ** 2).sum(1)
    t0 = time.perf_counter()
    res = method.minimize(lambda i: float(f[i]), X, budget=steps, seed=seed, by_index=True)
    wall = time.perf_counter() - t0
    st = res.step_times
    return {"n": n, "steps": steps, "d": d, "decision_total_s": float(st.sum()), "decision_median_s": float(np.median(st[1:])),
            "wall_s": wall}


def growth_exponent(xs, ys) -> float | None:
    """Slope of log(time) against log(size): time ~ size^slope; None with fewer than two distinct sizes
    (a size measured twice has no slope)."""
    xs = np.asarray(xs, float)
    if len(np.unique(xs)) < 2:
        return None
    return float(np.polyfit(np.log(xs), np.log(np.asarray(ys, float)), 1)[0])


def optuna_ask_time(sampler: str, t: int, d: int = 2, repeats: int = 5, seed: int = 0) -> float:
    """Median seconds of one Optuna ``ask`` plus its ``d`` ``suggest_float`` calls (where the sampler
    decides), in a study with ``t`` completed trials over ``[0, 1]^d``; ``sampler`` is ``"tpe"``
    (``TPESampler``, defaults) or ``"icee"`` (:class:`~icee_bo.integrations.optuna.ICEESampler`,
    defaults). Each timed trial is then failed, so every ask sees the same ``t`` completed trials."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if sampler == "tpe":
        smp = optuna.samplers.TPESampler(seed=seed)
    else:
        from icee_bo.integrations.optuna import ICEESampler

        smp = ICEESampler(seed=seed)
    study = optuna.create_study(sampler=smp)
    rng = np.random.default_rng(seed)
    dists = {f"x{j}": optuna.distributions.FloatDistribution(0.0, 1.0) for j in range(d)}
    X = rng.random((t, d))
    study.add_trials([optuna.trial.create_trial(params={f"x{j}": float(x[j]) for j in range(d)}, distributions=dists,
                                                value=float(np.sin(6 * x).sum())) for x in X])
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        trial = study.ask()
        for j in range(d):
            trial.suggest_float(f"x{j}", 0.0, 1.0)
        times.append(time.perf_counter() - t0)
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
    return float(np.median(times[1:]))
