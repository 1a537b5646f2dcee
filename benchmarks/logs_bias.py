"""ICEE vs ICEE-biased, for BO: train on logs from a strongly biased policy, with and without
importance weights, and compare the regret of the two learned policies.

The logging policy is a greedy local search: with probability 0.9 it samples close to the
incumbent (a Gaussian of width 0.03·sqrt(d)), else uniformly; its probabilities are recorded.

Usage: python benchmarks/logs_bias.py --out benchmarks/results/v1/logs-bias [--steps 1500]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import torch

from icee_bo.benchmarks import build_tasks, run_all, summarize
from icee_bo.config import TrainConfig
from icee_bo.data import logged_batches
from icee_bo.logged_trajectories import LoggedTrajectory, validate_logs
from icee_bo.model import ModelConfig
from icee_bo.policies import PolicyConfig, rollout
from icee_bo.priors import GPPriorConfig, sample_gp_tasks
from icee_bo.training import train


def make_logs(n_traj: int, n: int, T: int, seed: int) -> list[LoggedTrajectory]:
    prior = GPPriorConfig(d_min=2, d_max=2, designs=("uniform",))
    greedy = PolicyConfig(weights=(0.0, 1.0, 0.0), epsilon_range=(0.1, 0.1), sigma_range=(0.03, 0.03))
    gen = torch.Generator().manual_seed(seed)
    logs = []
    for _ in range(n_traj // 64):
        tasks = sample_gp_tasks(prior, 64, n, gen)
        tr = rollout(tasks, greedy, T, gen)
        for b in range(64):
            logs.append(LoggedTrajectory(tasks.x[b, :, :2].double().numpy(), tr.index[b].numpy(),
                                         tr.y[b].double().numpy(), tr.prob[b].double().numpy()))
    return validate_logs(logs)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--trajectories", type=int, default=2048)
    p.add_argument("--tasks", type=int, default=30)
    args = p.parse_args()
    out = Path(args.out)
    logs = make_logs(args.trajectories, 256, 30, seed=123)
    base = TrainConfig(objective="sparse", prior=GPPriorConfig(d_min=2, d_max=2),
                       model=ModelConfig(width=64, heads=4, history_layers=2, candidate_layers=2, score_rule="logit"),
                       steps=args.steps, batch_size=32, prefixes=4, t_max=29, n_range=(256, 256), lr=1e-3,
                       warmup=100, val_every=max(100, args.steps // 5), val_tasks=32, val_budget=30)
    specs = build_tasks("gp-prior", dims=(2,), n=256, count=args.tasks)
    table = {}
    for weighting in ("importance", "none"):
        cfg = dataclasses.replace(base, weighting=weighting)
        folder = out / f"model-{weighting}"
        train(cfg, folder, resume=True, progress=False, source=logged_batches(logs, cfg))
        recs = run_all(specs, ["icee-greedy", "icee-sample"], [0], 30, out / f"bench-{weighting}",
                       model=str(folder), progress=False)
        table[weighting] = summarize(recs)
    recs = run_all(specs, ["random"], [0], 30, out / "bench-random", progress=False)
    table["random"] = summarize(recs)
    lines = ["| training objective | method | regret@10 | regret@25 |", "|---|---|---|---|"]
    for w, s in table.items():
        for m, row in s["methods"].items():
            lines.append(f"| {w} | {m} | {row[10]['regret']:.4f} ± {row[10]['se']:.4f} | {row[25]['regret']:.4f} ± {row[25]['se']:.4f} |")
    md = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(md)
    (out / "summary.json").write_text(json.dumps(table, indent=2))
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
