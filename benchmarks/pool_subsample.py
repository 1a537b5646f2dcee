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

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from icee_bo import Optimizer
from icee_bo.benchmarks.runner import initial_indices, read_records, regret_curves
from icee_bo.benchmarks.scoreboard import floored_ratio
from icee_bo.benchmarks.suites import make_task
from icee_bo.routing import default_identity

ROOT = Path(__file__).resolve().parent / "results" / "scoreboard"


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


def run(suite: str, k: int, budget: int, seeds: list[int]) -> None:
    recs = read_records(ROOT / suite)
    pairs = sorted({(r["task"], r["seed"]): r["spec"] for r in recs
                    if r.get("status") == "ok" and r["method"] == "gp-ei" and r["seed"] in seeds}.items())
    opt, out = SubsetOptimizer(k), []
    for (name, seed), spec in pairs:
        task = make_task(spec)
        init = initial_indices(task.design_key or task.name, len(task.X), seed, 1)
        obs_rng = np.random.default_rng([seed, 99])
        res = opt.minimize(lambda i: task.observe(i, obs_rng), task.X, budget=min(budget, len(task.X)), seed=seed,
                           initial_indices=init, by_index=True, categorical=list(task.categorical) or None)
        frac = regret_curves(task.values, res.indices)[1]
        out.append(dict(task=name, seed=seed, n=len(task.X), scale_free=frac.tolist(), indices=res.indices.tolist()))
    folder = ROOT / "experiments" / f"pool-{k}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{suite}.json").write_text(json.dumps(out))


def table(k: int) -> str:
    ident = default_identity()
    lines = [f"| suite | runs | budgets | pool-{k} / full pool | pool-{k} / GP-EI | full pool / GP-EI | pool-{k} / TPE | full pool / TPE |",
             "|---|---|---|---|---|---|---|---|"]
    for f in sorted((ROOT / "experiments" / f"pool-{k}").glob("*.json")):
        suite, runs = f.stem, json.loads(f.read_text())
        base = {}
        for r in read_records(ROOT / suite):
            if r.get("status") == "ok" and (r["method"] in ("gp-ei", "tpe") or (r["method"] == "icee-greedy" and r.get("model") == ident)):
                base[(r["method"], r["task"], r["seed"])] = r["scale_free"]
        runs = [r for r in runs if all((m, r["task"], r["seed"]) in base for m in ("icee-greedy", "gp-ei", "tpe"))]
        n = float(np.mean([r["n"] for r in runs]))
        budgets = [b for b in (10, 25, 50, 100) if b <= len(runs[0]["scale_free"])]
        mean = lambda src, b: float(np.mean([src(r)[b - 1] for r in runs]))
        cols = {name: [] for name in ("ref", "sub_gp", "ref_gp", "sub_tpe", "ref_tpe")}
        for b in budgets:
            sub = mean(lambda r: r["scale_free"], b)
            ref, gp, tpe = (mean(lambda r, m=m: base[(m, r["task"], r["seed"])], b) for m in ("icee-greedy", "gp-ei", "tpe"))
            pairs = ((sub, ref), (sub, gp), (ref, gp), (sub, tpe), (ref, tpe))
            for name, v in zip(cols, (floored_ratio(a, b, n) for a, b in pairs)):
                cols[name].append(f"{v:.2f}")
        lines.append(f"| {suite} | {len(runs)} | {'/'.join(map(str, budgets))} | " + " | ".join(" / ".join(v) for v in cols.values()) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--suite", required=True)
    r.add_argument("--k", type=int, default=256)
    r.add_argument("--budget", type=int, default=50)
    r.add_argument("--seeds", type=int, nargs="+", default=[0])
    t = sub.add_parser("table")
    t.add_argument("--k", type=int, default=256)
    a = p.parse_args()
    torch.set_num_threads(1)
    if a.cmd == "run":
        run(a.suite, a.k, a.budget, a.seeds)
    else:
        print(table(a.k))


if __name__ == "__main__":
    main()
