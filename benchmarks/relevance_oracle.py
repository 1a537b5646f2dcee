"""Would per-dimension distance scales help the shipped v10's decisions? (issue 18; the idea behind ``cfg.relevance``)

The shipped models' distance bias is isotropic. This replays the shipped default's committed runs of a suite and, at a
few history lengths, lets the shipped v10 decide twice: as shipped, and with the candidate path's positions scaled per
dimension by a GP's fitted lengthscales (``scale_j = geomean(l) / l_j``, within the relevance head's bounds; the
scales are set through an untrained relevance head, so nothing else changes). It prints, per step, how good each
decision is: the fraction of the pool strictly better than the chosen candidate (0 is the best candidate, a random
one averages 0.5), mean and median over runs, beside GP-EI's choice from the same GP and history.

    OMP_NUM_THREADS=1 python benchmarks/relevance_oracle.py --suite sklearn-grids --steps 10 25 50

One decision per history, not a campaign: the histories are the default's own, so this measures the next choice only.
``--campaign START BUDGET`` continues each noise-free run instead, from its first START evaluations to BUDGET, with v10
and a GP refitted to the history at every step for its scales, and prints the regret at BUDGET against the default's
own run (on these suites the default is v10 as shipped), run by run:

    OMP_NUM_THREADS=1 python benchmarks/relevance_oracle.py --suite gp-d4 --campaign 25 50
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import torch

from icee_bo.baselines.gp import GPEI, fit_gp
from icee_bo.benchmarks.runner import model_identity
from icee_bo.benchmarks.suites import make_task
from icee_bo.checkpoints import load_model, shipped_model_path
from icee_bo.decision import CandidateScorer
from icee_bo.model import ICEEModel, standardize
from icee_bo.relevance import RELEVANCE_LOG_BOUND
from icee_bo.warm_start import warm_start

ROOT = Path(__file__).resolve().parent / "results" / "scoreboard"


def _unit(X: np.ndarray) -> np.ndarray:
    lo, hi = X.min(0), X.max(0)
    return (X - lo) / np.where(hi > lo, hi - lo, 1.0)


def _better(values: np.ndarray, scores: np.ndarray, history: np.ndarray) -> float:
    s = scores.copy()
    s[history] = -np.inf
    return float((values < values[int(np.argmax(s))]).mean())


def _set_gp_scales(scaled, U: np.ndarray, idx: np.ndarray, y: np.ndarray):
    """Fit a GP to the history and set ``scaled``'s relevance bias so that its scales are ``geomean(l) / l_j``
    (within the head's bounds); returns the GP."""
    gp = fit_gp(torch.tensor(U[idx]), y)
    ls = gp.covar_module.lengthscale.detach().double().numpy().ravel()
    b = RELEVANCE_LOG_BOUND * 0.97
    log_scale = np.clip(np.log(ls).mean() - np.log(ls), -b, b)
    with torch.no_grad():
        scaled.relevance.bias.zero_()
        scaled.relevance.bias[: len(ls)] = torch.tensor(RELEVANCE_LOG_BOUND * np.arctanh(log_scale / RELEVANCE_LOG_BOUND))
    return gp


def _campaigns(suite: str, runs: list, plain, scaled, start: int, budget: int) -> None:
    """Each run continued from its first ``start`` evaluations to ``budget`` by v10 with the GP's scales; printed
    against the default's own run (v10 as shipped on these suites) at ``budget``, run by run."""
    logs, wins, losses = [], 0, 0
    for r in runs:
        if r["spec"].get("noisy") or len(r["indices"]) < budget:
            continue
        task = make_task(r["spec"])
        U, values = _unit(np.asarray(task.X, float)), np.asarray(task.values, float)
        x = torch.tensor(U[None], dtype=torch.float32)
        idx, y = list(r["indices"][:start]), list(r["y"][:start])
        scorer = CandidateScorer(scaled, x, threads=1)  # the candidates' part does not read the scales: built once
        while len(idx) < budget:
            _set_gp_scales(scaled, U, np.asarray(idx), np.asarray(y))
            with torch.inference_mode():
                scores = scorer.log_scores(torch.tensor([idx]), torch.tensor([y]))[0].numpy()
            scores[idx] = -np.inf
            i = int(np.argmax(scores))
            idx.append(i)
            y.append(float(values[i]))
        floor = 0.5 / len(values)
        mine = max(float((values < min(values[idx])).mean()), floor)
        ref = max(float((values < min(values[r["indices"][:budget]])).mean()), floor)
        logs.append(math.log(mine / ref))
        wins, losses = wins + (mine < ref), losses + (mine > ref)
    logs = np.asarray(logs)
    half = 1.96 * logs.std(ddof=1) / math.sqrt(len(logs)) if len(logs) > 1 else math.nan
    print(f"| {suite} | {len(logs)} | {start} -> {budget} | {math.exp(logs.mean()):.2f} "
          f"[{math.exp(logs.mean() - half):.2f}, {math.exp(logs.mean() + half):.2f}] | {wins}-{losses} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", required=True)
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 25, 50])
    ap.add_argument("--campaign", type=int, nargs=2, metavar=("START", "BUDGET"),
                    help="instead: continue each run from its first START evaluations to BUDGET, v10 with the GP's "
                         "scales (refitted every step) against the default's own run, run by run")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    plain = load_model(shipped_model_path("v10"))
    scaled = ICEEModel(dataclasses.replace(plain.cfg, relevance=True)).eval()
    warm_start(scaled, plain)
    default = model_identity(None)
    runs = [json.loads(line) for line in open(ROOT / args.suite / "runs.jsonl")]
    runs = [r for r in runs if r.get("model") == default and r["method"] == "icee-greedy"]
    if not runs:
        raise SystemExit(f"no runs of the shipped default ({default[:8]}...) in {args.suite}")
    if args.campaign:
        return _campaigns(args.suite, runs, plain, scaled, *args.campaign)
    out = {s: {"v10": [], "v10 + GP scales": [], "GP-EI": []} for s in args.steps}
    for r in runs:
        task = make_task(r["spec"])
        U, values = _unit(np.asarray(task.X, float)), np.asarray(task.values, float)
        x = torch.tensor(U[None], dtype=torch.float32)
        scorers = {"v10": CandidateScorer(plain, x, threads=1), "v10 + GP scales": CandidateScorer(scaled, x, threads=1)}
        for s in args.steps:
            idx, y = np.asarray(r["indices"][:s]), np.asarray(r["y"][:s])
            gp = _set_gp_scales(scaled, U, idx, y)
            with torch.inference_mode():
                for name, scorer in scorers.items():
                    scores = scorer.log_scores(torch.tensor(idx[None]), torch.tensor(y[None]))
                    out[s][name].append(_better(values, scores[0].numpy(), idx))
                yt = torch.tensor(y).view(1, -1)
                z = standardize(yt, torch.ones_like(yt, dtype=torch.bool))[0][0]
                ei = GPEI().acquisition(gp, z)(torch.tensor(U).unsqueeze(1)).numpy()
            out[s]["GP-EI"].append(_better(values, ei, idx))
    print(f"{args.suite}: {len(runs)} runs of the shipped default; the next decision's fraction of the pool better "
          "than it, mean / median over runs\n")
    print("| evaluations | v10 | v10 + GP scales | GP-EI | GP scales better-worse than v10 |")
    print("|---|---|---|---|---|")
    for s in args.steps:
        o = out[s]
        cell = lambda v: f"{np.mean(v):.3f} / {np.median(v):.3f}"
        wins = sum(a < b for a, b in zip(o["v10 + GP scales"], o["v10"]))
        losses = sum(a > b for a, b in zip(o["v10 + GP scales"], o["v10"]))
        print(f"| {s} | {cell(o['v10'])} | {cell(o['v10 + GP scales'])} | {cell(o['GP-EI'])} | {wins}-{losses} |")


if __name__ == "__main__":
    main()
