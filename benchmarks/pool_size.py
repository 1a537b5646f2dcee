"""Does a model decide worse as the candidate set grows? Each configuration on random K-row subsets of one HPO
benchmark's tables (issue 18; stop 35).

For each table, seed and K, one subset of K rows (drawn with ``numpy.random.default_rng([seed, K])``) is the
candidate set of a campaign that starts from its first row; the regret is the fraction of the subset strictly
better than the best found (the scoreboard's), averaged over tables and seeds. The training range is 128-320
candidates, and FCNet's tables hold 62,208 rows.

    python benchmarks/pool_size.py v3-ei=v3:ei v19-pi=models/ablation/v19-step2065:pi \
        --sizes 256 1024 8192 --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse

import numpy as np

from icee_bo import Optimizer
from icee_bo.benchmarks.hpo_tables import BENCHMARKS, dataset_names
from icee_bo.benchmarks.runner import regret_curves
from icee_bo.benchmarks.scoreboard import parse_config
from icee_bo.benchmarks.suites import make_task


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", type=parse_config, help="LABEL=MODEL:ACQUISITION (MODEL: a shipped name or a checkpoint folder)")
    p.add_argument("--benchmark", default="fcnet", choices=sorted(BENCHMARKS))
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 1024, 8192])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--budgets", type=int, nargs="+", default=[10, 25])
    a = p.parse_args(argv)
    configs = {label: dict(model=model, acquisition=acq) for label, model, acq in a.configs}
    print(f"{a.benchmark}: mean fraction of the subset better than the best found at {' / '.join(map(str, a.budgets))}"
          f" evaluations, over {len(dataset_names(a.benchmark))} tables x {len(a.seeds)} seeds\n")
    print("| K | " + " | ".join(configs) + " |")
    print("|---|" + "---|" * len(configs))
    for k in a.sizes:
        out = {label: [] for label in configs}
        for ds in dataset_names(a.benchmark):
            task = make_task(dict(kind="hpo", benchmark=a.benchmark, dataset=ds, noisy=False))
            for seed in a.seeds:
                rows = np.random.default_rng([seed, k]).choice(len(task.X), min(k, len(task.X)), replace=False)
                X, v = task.X[rows], task.values[rows]
                for label, kw in configs.items():
                    res = Optimizer(**kw).minimize(lambda i: float(v[i]), X, budget=max(a.budgets), seed=seed,
                                                   initial_indices=[0], by_index=True,
                                                   categorical=list(task.categorical) or None)
                    frac = regret_curves(v, res.indices)[1]
                    out[label].append([frac[b - 1] for b in a.budgets])
        cells = [" / ".join(f"{100 * m:.2f}%" for m in np.mean(out[label], 0)) for label in configs]
        print(f"| {k} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
