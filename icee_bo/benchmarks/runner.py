"""Run methods on benchmark tasks under one protocol; one JSON line per run; resumable.

Protocol (as HPO-B's): for each (task, seed) every method starts from the same initial
indices, gets the same budget, and is timed on its own decisions only (``step_times``
exclude evaluation). A run that raises is recorded with ``status="failed"`` and its
traceback, and the other runs go on. Runs already in ``runs.jsonl`` are skipped.

Storage: a folder's runs are ``runs.jsonl.gz`` (committed results, gzip-compressed) and/or
``runs.jsonl`` (plain JSON lines). :func:`read_records` reads both, the ``.gz`` first; new runs are
always appended to the plain ``runs.jsonl`` beside it, so a compressed folder is never rewritten and
a killed run can tear only the plain file's last line.
"""

from __future__ import annotations

import gzip
import json
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from icee_bo.benchmarks.suites import make_task
from icee_bo.core import registry
from icee_bo.errors import InputError

__all__ = ["METHODS", "make_method", "initial_indices", "regret_curves", "run_one", "run_all", "read_records", "run_key"]

METHODS = tuple(registry.METHODS)  # the benchmark methods: names of the one registry's table


def make_method(name: str, model: str | None = None, task=None):
    """A proposer by name (:data:`icee_bo.core.registry.METHODS`).

    ``icee-<mode>`` uses the model's default acquisition and candidate path, ``icee-<mode>-<pi|ei>``
    a given acquisition (``icee-greedy-pred-<pi|ei|ucb>``: one read from a predictive head), ``icee-greedy-fast`` the cascade (``shortlist="auto"``) and
    ``icee-greedy-exact`` the full model on every candidate (``shortlist=None``); ``tpe`` is Optuna's
    TPE snapped to the candidates (:mod:`icee_bo.baselines.tpe`);
    ``model`` is an ICEE checkpoint folder (default: the shipped model). ``oracle-*`` need a
    gp-prior ``task`` (its true hyperparameters).

    Raises:
        InputError: unknown name (the message lists :data:`METHODS`), or an oracle without a GP task.
    """
    return registry.make_method(name, model=model, hyper=None if task is None else task.hyper)


def initial_indices(task_name: str, n: int, seed: int, n_init: int = 1) -> list[int]:
    """The shared initial design of (task, seed): the same for every method."""
    h = int.from_bytes(task_name.encode()[:16].ljust(16, b"\0"), "little") % (2**32)
    rng = np.random.default_rng([seed, h, n])
    return rng.choice(n, size=n_init, replace=False).tolist()


def regret_curves(values: np.ndarray, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Regret after each evaluation.

    Args:
        values: ``(N,)`` true values of the pool (lower is better).
        chosen: ``(t,)`` evaluated indices in order.

    Returns:
        ``normalised``: ``(best true value so far - min) / (max - min)``;
        ``scale_free``: fraction of the pool strictly better than the best so far.
    """
    best = np.minimum.accumulate(values[chosen])
    lo, hi = values.min(), values.max()
    norm = (best - lo) / (hi - lo) if hi > lo else np.zeros_like(best)
    sorted_vals = np.sort(values)
    frac = np.searchsorted(sorted_vals, best, side="left") / len(values)
    return norm, frac


def run_key(spec: dict, method: str, seed: int, budget: int, model_id: str | None = None) -> str:
    """The identity of one run; ICEE runs include their model's weights digest, so a rerun with
    another ``--model`` is not mistaken for a finished one."""
    key = {"spec": spec, "method": method, "seed": seed, "budget": budget}
    if method.startswith("icee") and model_id is not None:
        key["model"] = model_id
    return json.dumps(key, sort_keys=True)


def model_identity(model: str | None) -> str:
    """The SHA-256 of an ICEE checkpoint's weights (``config.json``'s ``weights_sha256``), or of the
    shipped default's routes (``model=None``; :func:`icee_bo.routing.default_identity`)."""
    from icee_bo.checkpoints import read_config
    from icee_bo.routing import default_identity

    return default_identity() if model is None else read_config(model)["weights_sha256"]


def run_one(spec: dict, method: str, seed: int, budget: int, model: str | None = None, n_init: int = 1,
            model_id: str | None = None) -> dict:
    """One run; never raises (failures are recorded)."""
    rec = {"key": run_key(spec, method, seed, budget, model_id), "spec": spec, "method": method, "seed": seed,
           "budget": budget}
    if method.startswith("icee") and model_id is not None:
        rec["model"] = model_id
    try:
        task = make_task(spec)
        rec.update(suite=task.suite, task=task.name, n=int(task.X.shape[0]), d=int(task.X.shape[1]))
        init = initial_indices(task.design_key or task.name, len(task.X), seed, n_init)
        obs_rng = np.random.default_rng([seed, 99])
        opt = make_method(method, model, task)
        f = lambda i: task.observe(i, obs_rng)
        t0 = time.perf_counter()
        res = opt.minimize(f, task.X, budget=min(budget, len(task.X)), seed=seed, initial_indices=init, by_index=True,
                           categorical=list(task.categorical) or None)
        wall = time.perf_counter() - t0
        norm, frac = regret_curves(task.values, res.indices)
        rec.update(status="ok", indices=res.indices.tolist(), y=res.y.tolist(),
                   y_true=task.values[res.indices].tolist(), step_times=res.step_times.tolist(),
                   regret=norm.tolist(), scale_free=frac.tolist(), decision_time=float(res.step_times.sum()),
                   wall_time=wall, initial_indices=init)
    except Exception as e:  # recorded, not raised: the other runs go on
        rec.update(status="failed", error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc())
    return rec


RUN_FILES = ("runs.jsonl.gz", "runs.jsonl")  # read in this order; new runs go to the plain one


def read_records(out: str | os.PathLike) -> list[dict]:
    """All records in ``out/runs.jsonl.gz`` then ``out/runs.jsonl`` (either may be absent; a torn
    last line from a killed run is ignored)."""
    recs = []
    for name in RUN_FILES:
        path = Path(out) / name
        if not path.is_file():
            continue
        text = gzip.decompress(path.read_bytes()).decode() if name.endswith(".gz") else path.read_text()
        for line in text.splitlines():
            try:
                recs.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return recs


def _worker_init(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)


def _run_star(args):
    return run_one(*args)


def run_all(specs: list[dict], methods: list[str], seeds: list[int], budget: int, out: str | os.PathLike,
            jobs: int = 1, model: str | None = None, progress: bool = True, retry_failed: bool = False) -> list[dict]:
    """Run every (task, method, seed) not already finished in ``out``; append records.

    Args:
        specs: task specs from :func:`~icee_bo.benchmarks.suites.build_tasks`.
        methods: names from :data:`METHODS`; seeds: seeds; budget: evaluations per run.
        out: output folder (``runs.jsonl`` is appended to, beside any ``runs.jsonl.gz``).
        jobs: parallel worker processes (1 runs in this process; timings are cleanest then).
        model: ICEE checkpoint folder, default the shipped model.
        retry_failed: run again the runs recorded as failed.

    Returns:
        All records now in ``out`` for the requested runs.
    """
    for m in methods:
        if m not in METHODS:
            raise InputError(f"Unknown method {m!r}; valid methods are {list(METHODS)}")
    for m in methods:
        if m.startswith("icee"):
            make_method(m, model)  # a bad checkpoint or an acquisition it lacks fails here, before any run
        if m.startswith("oracle") and any(s["kind"] != "gp" for s in specs):
            raise InputError(f"{m} runs on the gp-prior suite only (it needs the true GP hyperparameters)")
    mid = model_identity(model) if any(m.startswith("icee") for m in methods) else None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = {r["key"]: r for r in read_records(out) if r.get("status") == "ok" or not retry_failed}
    todo = []
    for spec in specs:
        for seed in seeds:
            s = {**spec, "k": seed} if spec["kind"] == "synthetic" else spec
            for m in methods:
                if run_key(s, m, seed, budget, mid) not in done:
                    todo.append((s, m, seed, budget, model, 1, mid))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="runs", dynamic_ncols=True)
    path = out / "runs.jsonl"
    if path.is_file() and path.stat().st_size and not path.read_bytes().endswith(b"\n"):
        with open(path, "a") as fh:  # a killed run left a torn last line: end it
            fh.write("\n")
    with open(path, "a") as fh:
        def write(rec):
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            done[rec["key"]] = rec
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"{rec.get('task', '')} {rec['method']} {rec['status']}")

        if jobs <= 1:
            for args in todo:
                write(run_one(*args))
        else:
            ex = ProcessPoolExecutor(jobs, initializer=_worker_init, initargs=(1,))
            try:
                for fut in as_completed([ex.submit(_run_star, a) for a in todo]):
                    write(fut.result())
            except BaseException:
                # Ctrl-C, SIGTERM (the CLI turns it into KeyboardInterrupt) or an error: leave no workers behind
                procs = list((ex._processes or {}).values())
                ex.shutdown(wait=False, cancel_futures=True)
                for pr in procs:
                    pr.terminate()
                for pr in procs:
                    pr.join(5)
                raise
            ex.shutdown()
    if bar is not None:
        bar.close()
    wanted = {run_key({**s, "k": sd} if s["kind"] == "synthetic" else s, m, sd, budget, mid)
              for s in specs for sd in seeds for m in methods}
    return [r for k, r in done.items() if k in wanted]
