"""Where each suite's optima lie in the unit cube: the per-coordinate distance to the nearest face
(``min(u, 1 - u)``, mean over the numeric columns) of each task's best candidate and best 1%, against a
random candidate's (issue 18: the GP prior's optima lean to the faces, the test functions' do not).

    python benchmarks/optimum_location.py configs/long/v7-bowl-add.toml configs/long/v10-inside.toml \
        > benchmarks/results/scoreboard/optimum-location.md

Each config given adds a row for its training prior (512 tasks of 3-8 dimensions, 256 candidates each).
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from icee_bo.benchmarks import build_tasks, make_task
from icee_bo.benchmarks.report import face_distance
from icee_bo.candidates import to_unit_cube
from icee_bo.config import load_config
from icee_bo.priors import sample_gp_tasks

SUITES = (("synthetic, 3-8-D", "synthetic", {}), ("gp-prior d = 4", "gp-prior", dict(dims=(4,), count=30)),
          ("gp-prior d = 8", "gp-prior", dict(dims=(8,), count=30)), ("hpobench", "hpobench", {}),
          ("fcnet", "fcnet", {}))


def _row(label: str, problems) -> str:
    """``problems``: (unit-cube candidates, values) pairs."""
    best, top, rand = [], [], []
    for U, values in problems:
        m = face_distance(U)
        order = np.argsort(values, kind="stable")
        best.append(m[order[0]])
        top.append(m[order[:max(1, len(order) // 100)]].mean())
        rand.append(m.mean())
    return f"| {label} | {len(best)} | {np.mean(best):.3f} | {np.mean(top):.3f} | {np.mean(rand):.3f} |"


def _suite(suite: str, kw: dict):
    for spec in build_tasks(suite, **kw):
        task = make_task(spec)
        cols = [j for j in range(task.X.shape[1]) if j not in set(task.categorical)]
        if len(cols) >= 3:
            yield to_unit_cube(np.asarray(task.X, dtype=np.float64)[:, cols]), task.values


def _prior(path: str):
    prior = load_config(path).prior
    tb = sample_gp_tasks(prior, 512, 256, torch.Generator().manual_seed(0))
    for b in range(512):
        d = int(tb.d[b])
        if d >= 3:
            yield tb.x[b, :, :d].double().numpy(), tb.f[b].double().numpy()


def main(argv=None) -> int:
    configs = sys.argv[1:] if argv is None else argv
    print("| problems | tasks | best candidate | best 1% | random candidate |")
    print("|---|---|---|---|---|")
    for label, suite, kw in SUITES:
        print(_row(label, _suite(suite, kw)))
    for path in configs:
        print(_row(f"prior of {path}", _prior(path)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
