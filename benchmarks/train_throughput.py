"""Training throughput levers (issue 18, item 4), side by side in one run on the long run's design.

    python benchmarks/train_throughput.py --config configs/long/v6-broad.toml --steps 16 --threads 1 \
        > benchmarks/results/speed/training.md

For the same pre-generated batches (one process, one thread unless --threads; pause any background
training first), it times an optimiser step (forward, backward, AdamW) in fp32, under CPU bf16 autocast
(matmuls on the AMX units; torch's CPU autocast keeps softmax, layer norm and the losses' reductions in
fp32), each with and without denormal floats flushed to zero, and under ``torch.compile``, and the data
generator's share of a step. For bf16 it also reports the loss's relative difference from fp32 on the
same weights and batches, and the cosine between the two gradients. Medians over ``--steps`` steps after ``--warmup`` untimed ones.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time

import torch

from icee_bo.config import load_config
from icee_bo.data import make_batch
from icee_bo.denormals import flush_denormals
from icee_bo.model import ICEEModel
from icee_bo.training.objective import batch_loss


def _step_times(model, batches, cfg, autocast: bool, warmup: int) -> list[float]:
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    denom = cfg.batch_size * cfg.prefixes
    times = []
    for i, b in enumerate(batches):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            loss = batch_loss(model, b, cfg, denom)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return times


def _parity(model, batches, cfg) -> tuple[float, float]:
    """Median relative loss difference and gradient cosine, bf16 autocast against fp32, same weights."""
    denom = cfg.batch_size * cfg.prefixes
    rel, cos = [], []
    for b in batches:
        grads = []
        losses = []
        for ac in (False, True):
            model.zero_grad(set_to_none=True)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=ac):
                loss = batch_loss(model, b, cfg, denom)
            loss.backward()
            losses.append(float(loss))
            grads.append(torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None]))
        rel.append(abs(losses[1] - losses[0]) / abs(losses[0]))
        cos.append(float(torch.nn.functional.cosine_similarity(grads[0], grads[1], dim=0)))
    return statistics.median(rel), statistics.median(cos)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/long/v6-broad.toml")
    p.add_argument("--steps", type=int, default=16)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-compile", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    cfg = load_config(a.config)
    n = a.steps + a.warmup
    t0 = time.perf_counter()
    batches = [make_batch(cfg, 10_000 + k) for k in range(n)]
    data_s = (time.perf_counter() - t0) / n
    torch.manual_seed(0)
    base = ICEEModel(cfg.model)
    rows = []
    fp32 = statistics.median(_step_times(copy.deepcopy(base), batches, cfg, False, a.warmup))
    rows.append(("fp32", fp32, ""))
    bf16 = statistics.median(_step_times(copy.deepcopy(base), batches, cfg, True, a.warmup))
    rel, cos = _parity(copy.deepcopy(base), batches[: min(6, n)], cfg)
    rows.append(("bf16 autocast", bf16, f"loss rel. diff {rel:.1e}, gradient cosine {cos:.4f}"))
    with flush_denormals():  # far keys' attention weights underflow into denormals, which x86 computes slowly
        flushed = statistics.median(_step_times(copy.deepcopy(base), batches, cfg, False, a.warmup))
        rows.append(("fp32, denormals flushed (what training uses)", flushed, ""))
        rows.append(("bf16 autocast, denormals flushed (--bf16)",
                     statistics.median(_step_times(copy.deepcopy(base), batches, cfg, True, a.warmup)), ""))
    if not a.no_compile:
        compiled = copy.deepcopy(base)
        tc = time.perf_counter()
        compiled.forward = torch.compile(compiled.forward, dynamic=True)
        times = _step_times(compiled, batches, cfg, False, a.warmup)
        first = time.perf_counter() - tc - sum(times)
        rows.append(("torch.compile (dynamic shapes)", statistics.median(times), f"{first:.0f} s before the timed steps"))
    print(f"# Training step levers ({a.config}, {a.threads} thread(s), median of {a.steps} steps)\n")
    print(f"Data generator: {data_s * 1000:.0f} ms per batch ({cfg.batch_size} tasks x {cfg.prefixes} prefixes x "
          f"{cfg.queries} queries), {data_s / (data_s + fp32):.0%} of an fp32 step with its data.\n")
    print("| step | ms per optimiser step | speed-up vs fp32 | notes |")
    print("|---|---|---|---|")
    for name, t, note in rows:
        print(f"| {name} | {t * 1000:.0f} | {fp32 / t:.2f}x | {note} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
