"""Decisions per second when B independent campaigns share one forward pass (issue 11).

Each of B campaigns has its own N candidates (d = 2) and a history of t points; one call of
``CandidateScorer.log_scores`` + ``choose`` decides for all B at once. The script reports the median
seconds per batched decision and B / that, on the device given (the CPU unless a GPU is present).

    python benchmarks/batched_campaigns.py --bs 1 64 1024 --n 1024 --t 50 --out benchmarks/results/v3/batched-cpu.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from icee_bo.checkpoints import load_model
from icee_bo.decision import CandidateScorer, choose


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bs", type=int, nargs="+", default=[1, 64, 1024])
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--t", type=int, default=50)
    p.add_argument("--d", type=int, default=2)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--shortlist", default=None, help="cascade shortlist (an integer) or none")
    p.add_argument("--model", default=None)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    dev = torch.device(a.device)
    model = load_model(a.model, device=dev)
    rows = []
    for B in a.bs:
        gen = torch.Generator().manual_seed(B)
        x = torch.rand(B, a.n, a.d, generator=gen).to(dev)
        scorer = CandidateScorer(model, x, acquisition=model.cfg.acquisition, threads=None,
                                 shortlist=None if a.shortlist in (None, "none") else int(a.shortlist))
        index = torch.stack([torch.randperm(a.n, generator=gen)[: a.t] for _ in range(B)]).to(dev)
        y = torch.randn(B, a.t, generator=gen, dtype=torch.float64).to(dev)
        excluded = torch.zeros(B, a.n, dtype=torch.bool, device=dev).scatter_(1, index, True)
        times = []
        for _ in range(a.repeats + 1):
            if dev.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            choose(scorer.log_scores(index, y), excluded, "greedy", None)
            if dev.type == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t0)
        s = float(np.median(times[1:]))
        rows.append({"B": B, "n": a.n, "t": a.t, "seconds_per_batched_decision": s, "decisions_per_s": B / s})
        print(f"B={B:>5} N={a.n} t={a.t}: {s * 1e3:.1f} ms per batched decision, {B / s:.0f} decisions/s", flush=True)
    device = torch.cuda.get_device_name(dev) if dev.type == "cuda" else f"cpu ({torch.get_num_threads()} threads)"
    out = {"device": device, "args": vars(a), "rows": rows}
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
