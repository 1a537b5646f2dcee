"""Speed levers of issue 20, each measured against the shipped default's exact path in one run.

Prints a markdown table: the median of repeated decisions (or of repeated calls of one
operation at the model's shapes), the lever's time, their ratio, and whether decisions agree.

    OMP_NUM_THREADS=2 python benchmarks/speed_levers.py [--levers threads ops trace compile queries onnx] > benchmarks/results/speed/levers.md

Run it on a quiet machine (pause any background training).
"""

from __future__ import annotations

import time

import numpy as np
import torch
import torch.nn.functional as F

from icee_bo import Optimizer
from icee_bo.decision import intra_op_threads

REPEATS = 60


def _median_ms(f, repeats: int = REPEATS) -> float:
    for _ in range(5):
        f()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3


def _decision(d: int, n: int = 1024, t: int = 50, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y = np.sin(6 * X).sum(1)
    index = torch.as_tensor(rng.choice(n, size=t, replace=False)).view(1, -1)
    opt = Optimizer()
    state = opt.prepare(X)
    return state, index, torch.as_tensor(y[index.numpy()])


def threads_rows() -> list[str]:
    rows = []
    for d in (2, 8):
        state, index, yh = _decision(d)
        base, choice = {}, {}
        for k in (1, 2):
            state.threads = k
            base[k] = _median_ms(lambda: state.log_scores(index, yh))
            choice[k] = int(state.log_scores(index, yh).argmax())
        same = choice[1] == choice[2]
        rows.append(f"| decision, d = {d}, N = 1,024, t = 50: 2 intra-op threads instead of 1 | {base[1]:.2f} | "
                    f"{base[2]:.2f} | {base[1] / base[2]:.2f}x | {'yes' if same else 'no'} |")
    return rows


def compile_rows() -> list[str]:
    state, index, yh = _decision(2)
    state.threads = 1
    eager = _median_ms(lambda: state.log_scores(index, yh))
    ref = state.log_scores(index, yh)
    m = state.model
    enc, score = m.encode_history, m.score
    try:
        m.encode_history = torch.compile(enc, dynamic=True)
        m.score = torch.compile(score, dynamic=True)
        t0 = time.perf_counter()
        state.log_scores(index, yh)
        first = time.perf_counter() - t0
        comp = _median_ms(lambda: state.log_scores(index, yh))
        out = state.log_scores(index, yh)
    finally:
        m.encode_history, m.score = enc, score
    same = int(out.argmax()) == int(ref.argmax())
    return [f"| decision, d = 2: `torch.compile` (inductor, dynamic shapes) of the history encoder and the "
            f"candidate path; first call {first:.0f} s | {eager:.2f} | {comp:.2f} | {eager / comp:.2f}x | "
            f"{'yes' if same else 'no'} (max score change {float((out - ref).abs().max()):.1e}) |"]


class _Traced(torch.nn.Module):
    """One of the model's two per-decision passes as a module (the tracer keeps its weights as parameters)."""

    def __init__(self, model, part: str):
        super().__init__()
        self.model, self.part = model, part

    def forward(self, *a):
        if self.part == "encode":
            return self.model.encode_history(*a)[0]
        q, xc, memory, xh, d, queries = a
        return self.model.score(q, xc, memory, None, xh, d, None, queries)


def trace_rows() -> list[str]:
    """``torch.jit.trace`` of the history encoder and the candidate path (without TorchScript's optimising passes,
    whose first two calls cost ~140 ms more), swapped into the same decision path (``CandidateScorer.log_scores``)
    and interleaved with the eager one decision by decision."""
    import warnings

    state, index, yh = _decision(2)
    state.threads = 1
    m = state.model
    enc, score = m.encode_history, m.score
    xh = state.x[:, index[0]]
    valid = torch.ones(yh.shape, dtype=torch.bool)
    ref = state.log_scores(index, yh)
    with warnings.catch_warnings(), torch.jit.optimized_execution(False):
        warnings.simplefilter("ignore")  # the tracer's warnings about the branches it fixes (all valid, d = 2)
        t0 = time.perf_counter()
        with torch.inference_mode():
            enc_t = torch.jit.trace(_Traced(m, "encode"), (xh, yh, valid, state.d), check_trace=False)
            memory = enc(xh, yh, valid, state.d)[0]
            score_t = torch.jit.trace(_Traced(m, "score"), (state.q, state.x, memory, xh, state.d, state.queries[0]),
                                      check_trace=False)
        traced_enc = lambda xh, y, v, d, cat=None: (enc_t(xh, y, v, d), None)  # every history entry valid: no mask
        # the scorer's cached candidate queries are an input of the trace, as of the eager path
        traced_score = lambda q, xc, mem, mask, xh, d, cat=None, queries=None: score_t(q, xc, mem, xh, d, queries)

        def decide(traced: bool):
            m.encode_history, m.score = (traced_enc, traced_score) if traced else (enc, score)
            return state.log_scores(index, yh)

        try:
            decide(True)
            one_off = time.perf_counter() - t0
            eager_ts, traced_ts = [], []
            for _ in range(5 * REPEATS):
                a = time.perf_counter(); decide(False); b = time.perf_counter(); out = decide(True); c = time.perf_counter()
                eager_ts.append(b - a); traced_ts.append(c - b)
        finally:
            m.encode_history, m.score = enc, score
    eager, tr = 1e3 * float(np.median(eager_ts)), 1e3 * float(np.median(traced_ts))
    same = torch.equal(out, ref)
    return [f"| decision, d = 2: `torch.jit.trace` of the history encoder and the candidate path, in the same decision "
            f"path, interleaved A/B; tracing and the first call {1e3 * one_off:.0f} ms once | {eager:.2f} | {tr:.2f} | "
            f"{eager / tr:.2f}x | {'yes, bitwise' if same else 'no'} |"]


def queries_rows() -> list[str]:
    """The candidate blocks' history-independent queries computed once per campaign (``CandidateScorer.queries``,
    the shipped path) against recomputed in every decision (what ``ICEEModel.score`` does without them),
    interleaved decision by decision in the same scorer, at the thread count ``threads="auto"`` picks."""
    rows = []
    for d, n, repeats in ((2, 1024, 5 * REPEATS), (8, 1024, 5 * REPEATS), (2, 100_000, 10)):
        state, index, yh = _decision(d, n)
        cached, recomputed = state.queries, [None] * len(state.queries)
        ts = {True: [], False: []}
        for i in range(repeats):
            for use in ((True, False) if i % 2 else (False, True)):
                state.queries = cached if use else recomputed
                t0 = time.perf_counter()
                out = state.log_scores(index, yh)
                ts[use].append(time.perf_counter() - t0)
                if not use:
                    ref = out
        state.queries = cached
        same = torch.equal(out, ref)
        base, lever = (1e3 * float(np.median(ts[k])) for k in (False, True))
        rows.append(f"| decision, d = {d}, N = {n:,}, t = 50: the candidate blocks' history-independent queries "
                    f"computed once per campaign, interleaved A/B ({state.threads or torch.get_num_threads()} thread(s)) | "
                    f"{base:.2f} | {lever:.2f} | {base / lever:.2f}x | {'yes, bitwise' if same else 'no'} |")
    return rows


class _Decision(torch.nn.Module):
    """The history encoder (its value features given) and the candidate path of one decision as one module, for
    export: every history entry valid, no categorical column, the scorer's cached candidate queries as inputs."""

    def __init__(self, model, d: int, acquisition: str):
        super().__init__()
        self.model, self.d, self.acquisition = model, d, acquisition

    def forward(self, xh, features, q, *queries):
        m, d = self.model, torch.full((1,), self.d, dtype=torch.long)
        memory, _ = m.encode_history(xh, None, torch.ones(xh.shape[:2], dtype=torch.bool), d, None, features)
        return m.log_policy(m.score(q, None, memory, None, xh, d, None, queries), self.acquisition)


def onnx_rows() -> list[str]:
    """The same decision run by ONNX Runtime (``pip install onnxruntime onnx``, not a dependency): the graph exported
    once by ``torch.onnx.export`` (dynamic t and N), the value features (``nanmedian``, which ONNX lacks) computed by
    torch, interleaved with the eager decision; decisions compared on 40 histories (t = 10-99), and the share of the
    exported graph's kernel time in matrix products from ONNX Runtime's profiler."""
    import collections
    import json
    import os
    import tempfile
    import warnings

    import onnxruntime as ort

    from icee_bo.model import history_features

    rows = []
    for d in (2, 8):
        state, index, yh = _decision(d)
        state.threads = 1
        m, acq = state.model, state.acquisition
        feats = lambda y: history_features(y.double(), torch.ones(y.shape, dtype=torch.bool), m.cfg.value_features)
        xh_of = lambda idx: state.x[:, idx[0]]
        inputs = ["xh", "features", "q"] + [f"queries{i}" for i in range(len(state.queries[0]))]
        axes = {"xh": {1: "t"}, "features": {1: "t"}, "q": {1: "N"}, "out": {1: "N"},
                **{k: {2: "N"} for k in inputs[3:]}}
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporter's notes on the branches it fixes
            path = os.path.join(tmp, "decision.onnx")
            t0 = time.perf_counter()
            with torch.no_grad():  # the exporter traces with autograd on: no inference tensors in its inputs
                args = tuple(a.clone() for a in (xh_of(index), feats(yh), state.q, *state.queries[0]))
                torch.onnx.export(_Decision(m, d, acq), args, path, input_names=inputs, output_names=["out"],
                                  dynamic_axes=axes, dynamo=False, opset_version=17)
            export_s = time.perf_counter() - t0
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = opts.inter_op_num_threads = 1
            t0 = time.perf_counter()
            sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
            session_s = time.perf_counter() - t0
            used = {i.name for i in sess.get_inputs()}
            fixed = {k: a.numpy() for k, a in zip(inputs, args) if k in used and k not in ("xh", "features")}

            def run(idx, y):
                with torch.inference_mode():
                    feed = {"xh": xh_of(idx).numpy(), "features": feats(y).numpy(), **fixed}
                return sess.run(None, feed)[0]

            rng = np.random.default_rng(1)
            agree, worst = 0, 0.0
            for i in range(40):
                t = int(rng.integers(10, 100))
                idx = torch.as_tensor(rng.choice(state.n, size=t, replace=False)).view(1, -1)
                y = torch.as_tensor(rng.standard_normal(t)).view(1, -1)
                ref = state.log_scores(idx, y).numpy()
                out = run(idx, y)
                worst = max(worst, float(np.abs(out - ref).max()))
                agree += int(out.argmax() == ref.argmax())
            ts = {True: [], False: []}
            for i in range(5 * REPEATS):
                for use in ((True, False) if i % 2 else (False, True)):
                    t0 = time.perf_counter()
                    run(index, yh) if use else state.log_scores(index, yh)
                    ts[use].append(time.perf_counter() - t0)
            opts.enable_profiling, opts.profile_file_prefix = True, os.path.join(tmp, "profile")
            prof = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
            feed = {"xh": xh_of(index).numpy(), "features": feats(yh).numpy(), **fixed}
            for _ in range(20):
                prof.run(None, feed)
            kernel = collections.Counter()
            for e in json.load(open(prof.end_profiling())):
                if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
                    kernel[e["args"]["op_name"]] += e["dur"]
        base, lever = (1e3 * float(np.median(ts[k])) for k in (False, True))
        share = kernel["MatMul"] / max(1, sum(kernel.values()))
        rows.append(f"| decision, d = {d}, N = 1,024, t = 50: ONNX Runtime (1 thread) runs the exported encoder and "
                    f"candidate path, interleaved A/B; export {export_s:.1f} s and session {1e3 * session_s:.0f} ms once; "
                    f"matrix products {100 * share:.0f}% of its kernel time | {base:.2f} | {lever:.2f} | "
                    f"{base / lever:.2f}x | {agree}/40 argmax, max score change {worst:.1e} |")
    return rows


def op_rows() -> list[str]:
    rows = []
    q, k, v = torch.randn(1, 4, 1024, 20), torch.randn(1, 4, 51, 20), torch.randn(1, 4, 51, 16)
    with intra_op_threads(1), torch.inference_mode():
        eager = _median_ms(lambda: torch.softmax(q @ k.transpose(-1, -2), -1) @ v, 200)
        sdpa = _median_ms(lambda: F.scaled_dot_product_attention(q, k, v, scale=1.0), 200)
        rows.append(f"| attention at the candidate path's shapes (4 heads, 1,024 queries, 51 keys): "
                    f"`F.scaled_dot_product_attention` instead of softmax and two products | {eager:.3f} | {sdpa:.3f} | "
                    f"{eager / sdpa:.2f}x | exact |")
        x, w, b = torch.randn(1024, 64), torch.randn(128, 64), torch.randn(128)
        xb, wb, bb = x.bfloat16(), w.bfloat16(), b.bfloat16()
        fp32 = _median_ms(lambda: F.linear(x, w, b), 200)
        bf16 = _median_ms(lambda: F.linear(xb, wb, bb), 200)
        cast = _median_ms(lambda: F.linear(x.bfloat16(), wb, bb).float(), 200)
        rows.append(f"| the candidate MLP's first layer (1,024 x 64 -> 128) in bf16 on AMX, inputs already bf16 | "
                    f"{fp32:.3f} | {bf16:.3f} | {fp32 / bf16:.2f}x | - |")
        rows.append(f"| the same with the fp32 -> bf16 -> fp32 casts an fp32 residual stream needs | {fp32:.3f} | "
                    f"{cast:.3f} | {fp32 / cast:.2f}x | - |")
    return rows


LEVERS = {"threads": threads_rows, "ops": op_rows, "trace": trace_rows, "compile": compile_rows, "queries": queries_rows,
          "onnx": onnx_rows}


def main(argv=None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levers", nargs="+", choices=list(LEVERS), default=list(LEVERS), help="which rows (default: all)")
    args = ap.parse_args(argv)
    torch.manual_seed(0)
    print("| lever | baseline ms | with the lever ms | speed-up | same decision |")
    print("|---|---|---|---|---|")
    for name in args.levers:
        for row in LEVERS[name]():
            print(row, flush=True)


if __name__ == "__main__":
    main()
