"""Score ablation checkpoints on fixed held-out task sets; write a markdown table.

Every checkpoint is scored on the same tasks: validation AUC (mean normalised regret over
budgets 5..50, greedy, one random first point; :func:`icee_bo.training.validation_auc`) on
(a) 256 GP-prior tasks (the default prior, d = 1..8, 32 per d) and (b) 256 HPO-like tasks
(irrelevant dimensions, input and output warps, table designs, heavy-tailed noise, kernel
sums; d = 1..8), with every acquisition the model has.

    python benchmarks/ablation.py runs/ablation/* --out benchmarks/results/v2/ablation/abl-d.md
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

from icee_bo.checkpoints import load_model, read_config
from icee_bo.config import TrainConfig
from icee_bo.priors import GPPriorConfig
from icee_bo.training import validation_auc

GP = GPPriorConfig(noise_prob=0.15, designs=("uniform", "sobol", "grid"))
HPO_LIKE = GPPriorConfig(noise_prob=0.5, warp_prob=0.7, irrelevant_prob=0.4, input_warp_prob=0.5, heavy_noise_prob=0.5,
                         sum_kernel_prob=0.3, designs=("table", "uniform", "grid"))
EVAL_SETS = {"gp": GP, "hpo-like": HPO_LIKE}


def score(folder: Path, d_max: int = 8) -> dict:
    model = load_model(folder)
    out = {"run": folder.parent.name if folder.name == "best" else folder.name, "folder": str(folder),
           "step": read_config(folder)["extra"].get("step")}
    for name, prior in EVAL_SETS.items():
        p = dataclasses.replace(prior, d_max=min(8, model.cfg.d_max), pad_to=model.cfg.d_max)
        cfg = TrainConfig(prior=p, model=model.cfg, seed=12345, val_tasks=256, val_n=256, val_budget=50)
        for a in model.cfg.acquisitions:
            torch.manual_seed(0)
            out[f"{name}/{a}"] = validation_auc(model, cfg, acquisition=a)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="training output folders (their final checkpoint is scored)")
    ap.add_argument("--best", action="store_true", help="score each run's best/ checkpoint instead")
    ap.add_argument("--out", required=True, help="markdown file to write (a .json beside it gets the numbers)")
    args = ap.parse_args(argv)
    rows = [score(Path(r) / "best" if args.best else Path(r)) for r in args.runs]
    cols = [f"{s}/{a}" for s in EVAL_SETS for a in ("pi", "ei")]
    lines = ["| run | step | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for r in rows:
        lines.append(f"| {r['run']} | {r['step']} | " + " | ".join(f"{r[c]:.4f}" if c in r else "-" for c in cols) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    Path(args.out).with_suffix(".json").write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
