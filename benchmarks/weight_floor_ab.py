"""Interleaved A/B of an attention weight floor (``icee_bo.attention.key_softmax``) against a plain softmax,
along real campaigns (issue 20).

    python benchmarks/weight_floor_ab.py > benchmarks/results/speed/weight-floor.md

The shipped default ``Optimizer()`` runs a greedy campaign of 50 decisions on a GP-like function (random Fourier
features; d = 2 routes
to v3, d = 8 to v2; N = 1,024 on one thread, exact path; N = 100,000 with the cascade on two threads); every 5th
history is then scored by both variants in turn, ``--repeats`` times each, in one process. ``--where`` puts the
floor in the full model's attention, the first stage's (the cascade), or both. Far history points get
attention weights of exp(-100) and less from the sharp heads' distance bias, which fall into float32's denormal
range without the floor; x86 arithmetic on denormals is many times slower. Pause any background training first.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time

import numpy as np
import torch

import icee_bo.attention as attention
import icee_bo.first_stage as first_stage
from icee_bo import Optimizer


def _plain(logits, key_mask=None):
    return torch.softmax(logits if key_mask is None else logits + key_mask, dim=-1)


class _Softmax:
    """``torch`` for the full model's attention module, with a chosen softmax."""

    def __init__(self, softmax):
        self.softmax = softmax

    def __getattr__(self, name):
        return getattr(torch, name)


def _full_model_floor(logits, dim):
    # key_softmax, with the real torch.softmax (the full model's attention module sees a patched torch; the key
    # mask is already added there)
    return torch.softmax(attention.floor_logits(logits), dim=dim)


WHERE = {"full": ("full",), "first-stage": ("first",), "both": ("full", "first")}


@contextlib.contextmanager
def _floor_off(where: str):
    """Plain softmaxes where the floor would be (the full model's attention calls ``torch.softmax``)."""
    saved = first_stage.key_softmax
    if "first" in WHERE[where]:
        first_stage.key_softmax = _plain
    try:
        yield
    finally:
        first_stage.key_softmax = saved


@contextlib.contextmanager
def _floor_on(where: str):
    saved = attention.torch
    if "full" in WHERE[where]:
        attention.torch = _Softmax(_full_model_floor)
    try:
        yield
    finally:
        attention.torch = saved


def _campaign(d: int, n: int, shortlist, threads: int, seed: int = 0):
    """The prepared state and the histories (every 5th) of a 50-decision greedy campaign."""
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    # a GP-like function at any N: 256 random Fourier features of an RBF kernel, lengthscale 0.2 sqrt(d)
    w, b = rng.normal(0.0, 1.0 / (0.2 * np.sqrt(d)), (d, 256)), rng.uniform(0, 2 * np.pi, 256)
    y = torch.as_tensor(np.cos(X @ w + b) @ rng.normal(0.0, np.sqrt(2 / 256), 256))
    state = Optimizer(shortlist=shortlist, threads=threads).prepare(X)
    index = [int(rng.integers(n))]
    histories = []
    for t in range(1, 51):
        idx = torch.tensor([index])
        scores = state.log_scores(idx, y[idx])
        if t % 5 == 0:
            histories.append((idx, y[idx]))
        scores = scores.clone()
        scores[0, idx[0]] = -float("inf")
        index.append(int(scores.argmax()))
    return state, histories


def _time(state, histories, repeats: int, where: str) -> tuple[list[float], list[float], int]:
    floor, plain, same = [], [], 0
    on, off = (lambda: _floor_on(where)), (lambda: _floor_off(where))
    for idx, yh in histories:
        with on():
            a = state.log_scores(idx, yh)
        with off():
            b = state.log_scores(idx, yh)
        same += int(a.argmax()) == int(b.argmax())
        for _ in range(repeats):  # interleaved, so drifts in the machine's speed hit both alike
            for variant, times in ((on, floor), (off, plain)):
                with variant():
                    t0 = time.perf_counter()
                    state.log_scores(idx, yh)
                    times.append(time.perf_counter() - t0)
    return floor, plain, same


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--where", choices=sorted(WHERE), default="both")
    a = p.parse_args(argv)
    print(f"Floor in: {a.where}\n")
    print("| set | decisions timed | plain softmax ms | with the floor ms | speed-up | same argmax |")
    print("|---|---|---|---|---|---|")
    for d, n, shortlist, threads in ((2, 1024, None, 1), (8, 1024, None, 1), (2, 100_000, None, 2), (2, 100_000, "auto", 2)):
        state, histories = _campaign(d, n, shortlist, threads)
        floor, plain, same = _time(state, histories, a.repeats if n < 10_000 else max(3, a.repeats // 4), a.where)
        f, p_ = np.median(floor) * 1e3, np.median(plain) * 1e3
        what = f"d = {d}, N = {n:,}, {'cascade' if shortlist else 'exact path'}, {threads} thread(s)"
        print(f"| {what} | {len(floor)} | {p_:.2f} | {f:.2f} | {p_ / f:.2f}x | {same}/{len(histories)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
