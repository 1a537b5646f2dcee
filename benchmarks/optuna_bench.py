"""ICEESampler against Optuna's TPESampler, GPSampler and RandomSampler in the same studies.

    python benchmarks/optuna_bench.py --out benchmarks/results/optuna --seeds 0 1 2 --budget 50
    python benchmarks/optuna_bench.py --out benchmarks/results/optuna --table-only > benchmarks/results/optuna/table.md

Problems:

* ``synthetic``: BoTorch test functions, 2-8-D, each coordinate ``suggest_float`` over the
  function's own bounds; regret is ``f(best) - f*``.
* ``hpobench`` / ``fcnet``: the tables through their native spaces: a categorical column is
  ``suggest_categorical`` over its choices; an ordered column is ``suggest_int`` when its levels are
  integers and ``suggest_float`` otherwise, over the column as the table stores it (log-scaled
  hyperparameters in log units, so this is Optuna's ``log=True`` float); the suggested
  configuration is snapped to the nearest table row (per column, the nearest level) and the
  objective is that row's mean. Regret is the fraction of the table strictly better than the best
  row found (scale-free), as in the project's other benchmarks.

Each (problem, seed, sampler) is one study of ``--budget`` trials; samplers are seeded with the
seed, and every study of a (problem, seed) gets the same first trial (enqueued), so the samplers
differ from their first decision on. Records (one JSON line per study: values, regret curve, the
per-trial time inside the sampler and the objective's own time) go to ``--out/runs.jsonl`` (read
together with a committed ``runs.jsonl.gz``) and finished studies are skipped.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

SYNTHETIC = [("Branin", None), ("Hartmann", 3), ("Levy", 4), ("Ackley", 4), ("Rosenbrock", 4),
             ("Hartmann", 6), ("StyblinskiTang", 8), ("Griewank", 8)]
SAMPLERS = ("icee", "tpe", "gp", "random")


def _sampler(name: str, seed: int):
    """A sampler by name; ``icee:key=value,...`` is ICEESampler with those settings (the candidate mix)."""
    import optuna

    if name.startswith("icee"):
        from icee_bo.integrations.optuna import ICEESampler

        kw = {}
        for item in filter(None, name.partition(":")[2].split(",")):
            k, v = item.split("=")
            kw[k] = int(v) if k != "radii" else tuple(float(r) for r in v.split("/"))
        return ICEESampler(seed=seed, **kw)
    return {"tpe": optuna.samplers.TPESampler, "gp": optuna.samplers.GPSampler,
            "random": optuna.samplers.RandomSampler}[name](seed=seed)


class Synthetic:
    def __init__(self, name: str, dim):
        from botorch import test_functions as tf

        self.fn = getattr(tf, name)(dim=dim) if dim else getattr(tf, name)()
        self.name = f"{name}{self.fn.dim}"
        self.bounds = self.fn.bounds.double().numpy()
        self.opt = float(self.fn.optimal_value)

    def first(self, seed: int) -> dict:
        u = np.random.default_rng([seed, 7]).random(self.fn.dim)
        return {f"x{j}": float(self.bounds[0, j] + u[j] * (self.bounds[1, j] - self.bounds[0, j]))
                for j in range(self.fn.dim)}

    def objective(self, trial) -> float:
        import torch

        x = [trial.suggest_float(f"x{j}", float(self.bounds[0, j]), float(self.bounds[1, j])) for j in range(self.fn.dim)]
        return float(self.fn.evaluate_true(torch.tensor([x], dtype=torch.float64))[0])

    def regret(self, values: np.ndarray) -> np.ndarray:
        return np.minimum.accumulate(values) - self.opt


class Table:
    def __init__(self, benchmark: str, dataset: str):
        from icee_bo.benchmarks.hpo_tables import load_table

        t = load_table(benchmark, dataset)
        self.name, self.X, self.values, self.cat = f"{benchmark}-{dataset}", t.X, t.mean, np.asarray(t.categorical)
        self.levels = [np.unique(self.X[:, j]) for j in range(self.X.shape[1])]
        self.sorted = np.sort(self.values)
        self.row = {tuple(r): i for i, r in enumerate(self.X.tolist())}
        # ordered columns whose levels are whole numbers are suggest_int, the others suggest_float
        self.integer = [not self.cat[j] and bool(np.all(lv == np.rint(lv))) for j, lv in enumerate(self.levels)]

    def _suggest(self, trial, j: int):
        lv = self.levels[j]
        if self.cat[j]:
            return float(trial.suggest_categorical(f"c{j}", [float(v) for v in lv]))
        if self.integer[j]:
            return float(trial.suggest_int(f"c{j}", int(lv[0]), int(lv[-1])))
        return trial.suggest_float(f"c{j}", float(lv[0]), float(lv[-1]))

    def first(self, seed: int) -> dict:
        i = int(np.random.default_rng([seed, 7]).integers(len(self.X)))
        return {f"c{j}": int(v) if self.integer[j] else float(v) for j, v in enumerate(self.X[i])}

    def snap(self, params: dict) -> int:
        key = tuple(float(lv[np.argmin(np.abs(lv - params[f"c{j}"]))]) for j, lv in enumerate(self.levels))
        return self.row[key]

    def objective(self, trial) -> float:
        vals = {f"c{j}": self._suggest(trial, j) for j in range(self.X.shape[1])}
        i = self.snap(vals)
        trial.set_user_attr("row", i)
        return float(self.values[i])

    def regret(self, values: np.ndarray) -> np.ndarray:
        best = np.minimum.accumulate(values)
        return np.searchsorted(self.sorted, best, side="left") / len(self.values)


def problems(suites) -> list:
    out = []
    if "synthetic" in suites:
        out += [Synthetic(n, d) for n, d in SYNTHETIC]
    from icee_bo.benchmarks.hpo_tables import dataset_names

    for b in ("hpobench", "fcnet"):
        if b in suites:
            out += [Table(b, d) for d in dataset_names(b)]
    return out


def run_study(problem, sampler_name: str, seed: int, budget: int) -> dict:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = _sampler(sampler_name, seed)
    times = []
    orig = sampler.sample_relative, sampler.sample_independent

    def timed(fn):
        def wrap(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                times.append(time.perf_counter() - t0)
        return wrap

    sampler.sample_relative, sampler.sample_independent = timed(orig[0]), timed(orig[1])
    study = optuna.create_study(sampler=sampler)
    study.enqueue_trial(problem.first(seed))
    per_trial, t_total = [], time.perf_counter()
    for _ in range(budget):
        n0 = len(times)
        t0 = time.perf_counter()
        trial = study.ask()
        value = problem.objective(trial)
        study.tell(trial, value)
        per_trial.append(sum(times[n0:]))  # seconds inside the sampler for this trial
    values = np.array([t.value for t in study.trials])
    extra = {}
    if sampler_name.startswith("icee"):  # which weights decided: the shipped default's routes
        from icee_bo.routing import ROUTES, default_identity

        extra = {"model": default_identity(), "routes": [f"{r.model}-{r.acquisition}" for r in ROUTES]}
    return {**extra, "problem": problem.name, "sampler": sampler_name, "seed": seed, "budget": budget,
            "values": values.tolist(), "regret": problem.regret(values).tolist(), "sampler_s": per_trial,
            "wall_s": time.perf_counter() - t_total}


def _key(r: dict) -> tuple:
    """A study's identity: problem, sampler, seed, budget, and for ICEE the weights that decided."""
    return r["problem"], r["sampler"], r["seed"], r["budget"], r.get("model") if r["sampler"].startswith("icee") else None


def current(records: list[dict], model: str) -> list[dict]:
    """The records of the peers and of ICEE studies decided by ``model`` (the shipped default's identity):
    studies of an earlier default stay in the files but never enter its table."""
    return [r for r in records if not r["sampler"].startswith("icee") or r.get("model") == model]


def table(records: list[dict], budgets=(10, 25, 50)) -> str:
    by = {}
    for r in records:
        by.setdefault(r["problem"], {}).setdefault(r["sampler"], []).append(r)
    kinds = {"synthetic": [p for p in by if not p.startswith(("hpobench", "fcnet"))],
             "hpobench": [p for p in by if p.startswith("hpobench")], "fcnet": [p for p in by if p.startswith("fcnet")]}
    lines = ["| problems | budget | " + " | ".join(f"{s} regret" for s in SAMPLERS) + " | icee / tpe | icee / gp | icee / random |",
             "|---|---|" + "---|" * (len(SAMPLERS) + 3)]
    for kind, probs in kinds.items():
        probs = [p for p in probs if all(s in by[p] for s in SAMPLERS)]
        if not probs:
            continue
        for b in budgets:
            med = {s: [] for s in SAMPLERS}
            for p in probs:
                for s in SAMPLERS:
                    med[s].append(float(np.median([r["regret"][min(b, len(r["regret"])) - 1] for r in by[p][s]])))
            floor = lambda v: max(v, 1e-9 if kind == "synthetic" else 0.5 / 30000)
            ratio = lambda s: math.exp(np.mean([math.log(floor(a) / floor(c)) for a, c in zip(med["icee"], med[s])]))
            lines.append(f"| {kind} ({len(probs)}) | {b} | " + " | ".join(f"{np.mean(med[s]):.4g}" for s in SAMPLERS)
                         + f" | {ratio('tpe'):.2f} | {ratio('gp'):.2f} | {ratio('random'):.2f} |")
    lines += ["", "Regret: mean over problems of the median over seeds; ratios: geometric mean over problems of the "
              "median ratios (below 1: ICEE better).", "",
              "| sampler | median ms per trial inside the sampler, trials 40-50 | median wall s per 50-trial study |",
              "|---|---|---|"]
    for s in SAMPLERS:
        rs = [r for r in records if r["sampler"] == s]
        if rs:
            late = [1e3 * float(np.median(r["sampler_s"][39:50])) for r in rs if len(r["sampler_s"]) >= 50]
            lines.append(f"| {s} | {np.median(late):.1f} | {np.median([r['wall_s'] for r in rs]):.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--suites", nargs="+", default=["synthetic", "hpobench", "fcnet"])
    p.add_argument("--samplers", nargs="+", default=list(SAMPLERS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--budget", type=int, default=50)
    p.add_argument("--table-only", action="store_true")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from icee_bo.benchmarks.runner import read_records
    from icee_bo.routing import default_identity

    path = out / "runs.jsonl"  # new studies are appended here, beside a committed runs.jsonl.gz
    ident = default_identity()
    recs = current(read_records(out), ident)
    if not a.table_only:
        done = {_key(r) for r in recs}
        with open(path, "a") as fh:
            for prob in problems(a.suites):
                for seed in a.seeds:
                    for s in a.samplers:
                        if (prob.name, s, seed, a.budget, ident if s.startswith("icee") else None) in done:
                            continue
                        rec = run_study(prob, s, seed, a.budget)
                        fh.write(json.dumps(rec) + "\n")
                        fh.flush()
                        recs.append(rec)
                        print(f"{prob.name} {s} seed {seed}: regret@{a.budget} {rec['regret'][-1]:.4g} "
                              f"({rec['wall_s']:.1f} s)", file=sys.stderr, flush=True)
    print(table(recs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
