"""Batch against sequential proposals with ICEE: regret per round and per evaluation.

Usage: python benchmarks/batch_study.py --out benchmarks/results/v1/batch-gp-prior-d2
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from icee_bo.benchmarks import build_tasks
from icee_bo.benchmarks.batch import batch_study


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--dims", type=int, default=2)
    p.add_argument("--tasks", type=int, default=30)
    p.add_argument("--evaluations", type=int, default=64)
    p.add_argument("--mode", default="greedy")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    specs = build_tasks("gp-prior", dims=(args.dims,), n=1024, count=args.tasks)
    recs = batch_study(specs, qs=(1, 4, 16), evaluations=args.evaluations, mode=args.mode)
    (out / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    lines = [f"GP prior d={args.dims}, N=1024, {args.tasks} functions, ICEE {args.mode}; mean normalised regret", "",
             "| q | scheme | after 2 rounds | after 4 rounds | @16 evals | @32 evals | @64 evals |", "|---|---|---|---|---|---|---|"]
    for key in sorted({(r["q"], r["scheme"]) for r in recs}):
        rs = [r for r in recs if (r["q"], r["scheme"]) == key]
        rr = lambda k: np.mean([r["round_regret"][min(k, len(r["round_regret"])) - 1] for r in rs])
        ev = lambda k: np.mean([r["regret"][k - 1] for r in rs])
        lines.append(f"| {key[0]} | {key[1]} | {rr(2):.4f} | {rr(4):.4f} | {ev(16):.4f} | {ev(32):.4f} | {ev(64):.4f} |")
    md = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
