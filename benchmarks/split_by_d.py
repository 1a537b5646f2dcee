"""Ratios to GP-EI of committed scoreboard runs, split by the tasks' dimension.

    python benchmarks/split_by_d.py --suite synthetic v2-PI=models/v2:pi default=default:default \
        ctl=models/ablation/robust-ab-ctl:pi rob=models/ablation/robust-ab-rob:pi
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.scoreboard import SCOREBOARD, floored_ratio, icee_method, paired_runs, parse_config, suite_records

ROOT = Path(__file__).resolve().parent / "results" / "scoreboard"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="synthetic", help="a scoreboard suite; its full form's runs")
    p.add_argument("--budgets", type=int, nargs="+", default=[10, 25, 50])
    p.add_argument("configs", nargs="+", type=parse_config, help="label=MODEL:ACQUISITION (MODEL 'default': Optimizer(); ACQUISITION 'default': the model's)")
    a = p.parse_args(argv)
    wanted = {label: (icee_method(acq), model_identity(model)) for label, model, acq in a.configs}
    entry = next(e for e in SCOREBOARD if e.name == a.suite)
    recs = suite_records(ROOT, entry, quick=False)
    runs: dict = {}
    for label, (method, mid) in wanted.items():
        for k, v in paired_runs(recs, [method, "gp-ei"], mid, method).items():
            runs.setdefault(label, {})[k] = v[method]
            runs.setdefault("gp-ei", {})[k] = v["gp-ei"]
    keys = set.intersection(*(set(v) for v in runs.values()))
    print("| d | paired runs | " + " | ".join(f"{k} / GP-EI @ {'/'.join(map(str, a.budgets))}" for k in wanted) + " |")
    print("|---|---|" + "---|" * len(wanted))
    ds = sorted({runs["gp-ei"][k]["d"] for k in keys})
    for lo, hi in [(d, d) for d in ds] + [(ds[0], ds[-1])]:
        ks = [k for k in keys if lo <= runs["gp-ei"][k]["d"] <= hi]
        n = float(np.mean([runs["gp-ei"][k]["n"] for k in ks]))
        cells = []
        for label in wanted:
            mean = lambda src, b: float(np.mean([runs[src][k]["scale_free"][b - 1] for k in ks]))
            cells.append(" / ".join(f"{floored_ratio(mean(label, b), mean('gp-ei', b), n):.2f}" for b in a.budgets))
        print(f"| {lo if lo == hi else f'{lo}-{hi}'} | {len(ks)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
