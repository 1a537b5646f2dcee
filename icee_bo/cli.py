"""Command line: ``icee-bo demo | train | bench | scale``. ``main()`` returns an exit code.

Building the parser imports neither torch nor the benchmarks (each command imports what it
needs), so ``icee-bo --help`` is quick; the bench options' lists of names are filled in only
when ``icee-bo bench --help`` is shown.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from icee_bo.errors import IceeBoError, InputError

__all__ = ["main"]


def _positive(args: argparse.Namespace, *names: str) -> None:
    for name in names:
        v = getattr(args, name)
        if v is not None and v < 1:
            raise InputError(f"--{name.replace('_', '-')} must be at least 1, got {v}")


def _distinct(args: argparse.Namespace, *names: str) -> None:
    for name in names:
        v = getattr(args, name)
        if v is not None and len(set(v)) != len(v):
            raise InputError(f"--{name} lists a value twice: {v}")


def _writable_dir(folder: str) -> None:
    """Create ``folder`` (or check it) before any work, so a bad path fails in one line at once."""
    p = Path(folder)
    if p.exists() and not p.is_dir():
        raise InputError(f"{folder} exists and is not a directory")
    p.mkdir(parents=True, exist_ok=True)
    if not os.access(p, os.W_OK):
        raise InputError(f"{folder} is not writable")


def _train(args: argparse.Namespace) -> int:
    from icee_bo.config import load_config
    from icee_bo.training import train

    from icee_bo.data import logged_batches, prior_batches

    cfg = load_config(args.config)
    if args.threads is not None:
        _positive(args, "threads")
        import torch

        torch.set_num_threads(args.threads)
    source = val_sampler = None
    if args.tables:
        from icee_bo.priors import TablePrior, load_tables

        val_sampler = TablePrior(load_tables(args.tables), pad_to=cfg.prior.pad_to)
        source = prior_batches(cfg, val_sampler)
    if args.logs:
        from icee_bo.logged_trajectories import load_logs

        if cfg.objective != "sparse":
            raise InputError("training on logs needs objective = \"sparse\" (and model.score_rule = \"logit\") in the config")
        source = logged_batches(load_logs(args.logs, d_max=cfg.model.d_max), cfg)
    dist = False
    if "RANK" in os.environ and "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1:
        import torch.distributed as td

        backend = "nccl" if args.device.startswith("cuda") else "gloo"
        td.init_process_group(backend)
        dist = True
        if args.device == "cuda":
            args.device = f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}"
    try:
        summary = train(cfg, args.out, resume=args.resume, device=args.device,
                        time_limit_s=None if args.minutes is None else 60 * args.minutes,
                        progress=not args.no_progress, source=source, val_sampler=val_sampler, bf16=args.bf16)
        if dist:  # the other ranks wait for rank 0's final validation: tearing gloo down under it aborted a rank
            td.barrier()
    finally:
        if dist:
            td.destroy_process_group()
    if int(os.environ.get("RANK", 0)) == 0:  # one summary per run, not one per DDP process
        print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()))
    return 0


def _bench(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from icee_bo.benchmarks import build_tasks, plot_regret, run_all, summarize, summary_markdown

    _positive(args, "budget", "tasks", "n", "jobs")
    _distinct(args, "seeds", "methods", "dims")
    specs = build_tasks(args.suite, dims=args.dims, n=args.n, count=args.tasks, variant=args.variant,
                        functions=args.functions, design=args.design, datasets=args.datasets, noisy=args.noisy,
                        standard_dims_only=args.standard_dims_only)
    if args.suite in ("gp-prior", "synthetic") and args.budget > args.n:
        raise InputError(f"--budget {args.budget} exceeds --n {args.n} candidates")
    _writable_dir(args.out)
    records = run_all(specs, args.methods, args.seeds, args.budget, args.out, jobs=args.jobs, model=args.model,
                      progress=not args.no_progress, retry_failed=args.retry_failed)
    out = Path(args.out)
    summary = summarize(records)
    where = {"gp-prior": f" d={','.join(map(str, args.dims))}, N={args.n}, variant {args.variant}",
             "synthetic": f" N={args.n}, {args.design} candidates" + (", standard dims" if args.standard_dims_only else ""),
             }.get(args.suite, " (noisy: one seed per evaluation)" if args.noisy else "")
    title = f"{args.suite}{where}: {len(specs)} task(s), seeds {args.seeds}, budget {args.budget}"
    md = summary_markdown(summary, title)
    (out / "summary.md").write_text(md)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_regret(records, out / "regret.png", title)
    print(md)
    return 0 if summary["failed"] == 0 else 1


def _demo(args: argparse.Namespace) -> int:
    import numpy as np

    from icee_bo import Optimizer
    from icee_bo.baselines import GPEI, RandomSearch
    from icee_bo.benchmarks import initial_indices, make_task, regret_curves

    task = make_task({"kind": "synthetic", "name": "Branin", "dim": None, "n": 1024, "design": "random", "k": 0})
    f = lambda i: float(task.values[i])
    init = initial_indices(task.name, len(task.X), 0)
    print(f"Minimising Branin on {len(task.X)} random candidates, budget {args.budget}, shared first point {init}")
    print(f"{'method':<12} {'best y':>10} {'norm. regret':>13} {'median s/decision':>18}")
    for opt in (Optimizer(mode="greedy"), Optimizer(mode="sample"), GPEI(), RandomSearch()):
        res = opt.minimize(f, task.X, budget=args.budget, seed=0, initial_indices=init, by_index=True)
        reg = regret_curves(task.values, res.indices)[0][-1]
        print(f"{opt.name:<12} {res.best_y:>10.4f} {reg:>13.5f} {np.median(res.step_times[1:]):>18.5f}")
    return 0


def _optuna_asks(args: argparse.Namespace) -> list[dict]:
    """Optuna's own ask (TPESampler, ICEESampler) with ``--t`` completed trials, in this same run."""
    from icee_bo.benchmarks.scale import OPTUNA_SAMPLERS, optuna_ask_time

    rows = []
    for smp in OPTUNA_SAMPLERS:
        s = optuna_ask_time(smp, args.t, d=args.d, repeats=args.repeats)
        rows.append({"sampler": smp, "t": args.t, "d": args.d, "seconds": s})
        print(f"optuna {smp:<5} ask with t={args.t} completed trials: {s * 1e3:.2f} ms", flush=True)
    return rows


def _scale(args: argparse.Namespace) -> int:
    import json

    from icee_bo.benchmarks import growth_exponent, make_method, time_decisions
    from icee_bo.benchmarks.scale import decision_breakdown

    _positive(args, "repeats", "n", "t", "d", "campaign_steps")
    if args.campaign_n < 0 or (args.campaign_n and args.campaign_n < args.campaign_steps):
        raise InputError(f"--campaign-n must be 0 or at least --campaign-steps, got {args.campaign_n}")
    _distinct(args, "methods")
    for name in ("ns", "ts"):
        if any(v < 1 for v in getattr(args, name)):
            raise InputError(f"--{name} must be positive integers, got {getattr(args, name)}")
    if args.t >= min(args.ns + [args.n]):
        raise InputError(f"--t {args.t} must be below every candidate count (--n, --ns)")
    if args.out:
        _writable_dir(str(Path(args.out).parent) or ".")
        if Path(args.out).is_dir():
            raise InputError(f"--out {args.out} is a directory; give a file name for the JSON")
    methods = {m: make_method(m, args.model) for m in args.methods}
    for name, m in methods.items():
        if name.startswith("icee"):
            m.threads = args.threads if args.threads == "auto" else int(args.threads)
    rows = []
    print(f"{'method':<12} {'N':>7} {'t':>5} {'median s/decision':>18}")

    def measure(n, t):
        for name, m in methods.items():  # side by side: same problem, same process, one after the other
            if name.startswith("gp") and n > args.gp_max_n:
                continue
            s = time_decisions(m, n, t, d=args.d, repeats=args.repeats)
            row = {"method": name, "n": n, "t": t, "seconds": s}
            extra = ""
            if name.startswith("icee"):
                row["breakdown"] = decision_breakdown(m, n, t, d=args.d, repeats=args.repeats)
                extra = "   (" + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in row["breakdown"].items()) + ")"
            rows.append(row)
            print(f"{name:<12} {n:>7} {t:>5} {s:>18.5f}{extra}", flush=True)

    for n in args.ns:
        measure(n, args.t)
    for t in args.ts:
        measure(args.n, t)
    optuna_rows = _optuna_asks(args) if args.optuna else []
    campaigns = []
    if args.campaign_n:
        from icee_bo.benchmarks.scale import campaign_decision_time

        for name, m in methods.items():
            if name.startswith("gp") and args.campaign_n > args.gp_max_n:
                continue
            c = {"method": name, **campaign_decision_time(m, args.campaign_n, args.campaign_steps, d=args.d)}
            campaigns.append(c)
            print(f"{name:<12} campaign N={c['n']} steps={c['steps']}: decisions {c['decision_total_s']:.2f} s in total "
                  f"(median {c['decision_median_s'] * 1e3:.1f} ms)", flush=True)
    import torch

    result = {"d": args.d, "threads": args.threads, "torch_threads": torch.get_num_threads(), "rows": rows,
              "campaigns": campaigns, "optuna_ask": optuna_rows, "exponents": {}, "ratios": {}}
    for name in methods:
        byn = [(r["n"], r["seconds"]) for r in rows if r["method"] == name and r["t"] == args.t]
        byt = [(r["t"], r["seconds"]) for r in rows if r["method"] == name and r["n"] == args.n]
        result["exponents"][name] = {"N": growth_exponent(*zip(*byn)) if byn else None,
                                     "t": growth_exponent(*zip(*byt)) if byt else None}
    base = [m for m in methods if m.startswith("gp")]
    for b in base:
        for m in methods:
            if m.startswith("icee"):
                pairs = {}
                for r in rows:
                    pairs.setdefault((r["n"], r["t"]), {})[r["method"]] = r["seconds"]
                result["ratios"][f"{b}/{m}"] = {f"N={n},t={t}": v[b] / v[m] for (n, t), v in sorted(pairs.items())
                                                if b in v and m in v}
    print(json.dumps({"exponents": result["exponents"], "ratios": result["ratios"]}, indent=2))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2))
    return 0


def _bench_names() -> dict[str, str]:
    from icee_bo.benchmarks.names import GP_VARIANTS, SUITES
    from icee_bo.core.registry import METHODS

    return {"@SUITES@": str(list(SUITES)), "@METHODS@": str(list(METHODS)), "@VARIANTS@": str(sorted(GP_VARIANTS))}


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Fills in the bench options' name lists (``@SUITES@``, ...) only when their help is shown."""

    def _expand_help(self, action):
        text = super()._expand_help(action)
        if "@" in text:
            for token, names in _bench_names().items():
                text = text.replace(token, names)
        return text


def build_parser() -> argparse.ArgumentParser:
    from icee_bo import __version__

    fmt = _Formatter
    p = argparse.ArgumentParser(prog="icee-bo", description="In-context exploration-exploitation for Bayesian optimisation.",
                                formatter_class=fmt)
    p.add_argument("--version", action="version", version=f"icee-bo {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a model from a TOML config", formatter_class=fmt)
    t.add_argument("--config", required=True, help="TOML file of TrainConfig fields")
    t.add_argument("--out", required=True, help="output folder (checkpoints, metrics)")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    t.add_argument("--device", default="cpu", help="cpu or cuda")
    t.add_argument("--minutes", type=float, default=None, help="stop (with a checkpoint) after this many minutes")
    t.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    t.add_argument("--threads", type=int, default=None,
                   help="intra-op threads (default: torch's, all cores); use 1 per run when runs share the cores")
    t.add_argument("--bf16", action="store_true",
                   help="bf16 autocast on the CPU (AMX); attention softmax and losses stay fp32")
    t.add_argument("--tables", default=None, help=".npz of user tables X_0, y_0, X_1, y_1, ... (a table prior)")
    t.add_argument("--logs", default=None, help=".npz of logged trajectories (see icee_bo.logged_trajectories.save_logs)")
    t.set_defaults(func=_train)

    b = sub.add_parser("bench", help="benchmark methods on a suite under one protocol", formatter_class=fmt)
    b.add_argument("--suite", required=True, help="one of @SUITES@")
    b.add_argument("--methods", nargs="+", default=["icee-greedy", "gp-ei", "random"], help="from @METHODS@")
    b.add_argument("--budget", type=int, default=50)
    b.add_argument("--seeds", type=int, nargs="+", default=[0])
    b.add_argument("--out", required=True, help="output folder; finished runs in it are skipped")
    b.add_argument("--jobs", type=int, default=1, help="parallel processes (1 gives the cleanest timings)")
    b.add_argument("--model", default=None, help="ICEE checkpoint folder (default: the shipped model)")
    b.add_argument("--dims", type=int, nargs="+", default=[2], help="gp-prior: input dimensions")
    b.add_argument("--n", type=int, default=1024, help="gp-prior/synthetic: number of candidates")
    b.add_argument("--tasks", type=int, default=50, help="gp-prior: functions per dimension")
    b.add_argument("--variant", default="in", help="gp-prior: one of @VARIANTS@")
    b.add_argument("--functions", nargs="+", default=None, help="synthetic, synthetic-wide: function names (default all)")
    b.add_argument("--standard-dims-only", action="store_true", help="synthetic: only each function's standard dimension")
    b.add_argument("--design", default="random", help="synthetic: random, sobol or grid (a full lattice of n = L^d) candidates")
    b.add_argument("--datasets", nargs="+", default=None, help="hpobench/fcnet/nasbench201/sklearn-grids: dataset names (default all)")
    b.add_argument("--noisy", action="store_true", help="hpobench/fcnet/nasbench201/sklearn-grids: one table seed (grids: one fold) per evaluation")
    b.add_argument("--retry-failed", action="store_true", help="rerun runs recorded as failed")
    b.add_argument("--no-progress", action="store_true")
    b.set_defaults(func=_bench)

    sc = sub.add_parser("scale", help="decision time against the number of candidates and the history length",
                        formatter_class=fmt)
    sc.add_argument("--methods", nargs="+", default=["icee-greedy", "gp-ei"])
    sc.add_argument("--ns", type=int, nargs="+", default=[100, 1000, 10000, 100000], help="candidate counts (at --t)")
    sc.add_argument("--ts", type=int, nargs="+", default=[10, 25, 50, 100, 200], help="history lengths (at --n)")
    sc.add_argument("--n", type=int, default=1024)
    sc.add_argument("--t", type=int, default=50)
    sc.add_argument("--d", type=int, default=2)
    sc.add_argument("--repeats", type=int, default=5)
    sc.add_argument("--gp-max-n", type=int, default=100000, help="skip GP methods above this N")
    sc.add_argument("--campaign-n", type=int, default=0, help="also time whole campaigns over this many candidates (0: no)")
    sc.add_argument("--campaign-steps", type=int, default=100, help="evaluations per timed campaign")
    sc.add_argument("--model", default=None)
    sc.add_argument("--threads", default="auto", help="ICEE intra-op threads per decision: auto or a number")
    sc.add_argument("--out", default=None, help="write the measurements as JSON here")
    sc.add_argument("--optuna", action="store_true",
                    help="also time Optuna's TPESampler and ICEESampler asks with --t completed trials (needs optuna)")
    sc.set_defaults(func=_scale)

    d = sub.add_parser("demo", help="ICEE against GP-EI and random search on one 2-D problem", formatter_class=fmt)
    d.add_argument("--budget", type=int, default=30)
    d.set_defaults(func=_demo)
    return p


def _sigterm(*_):
    raise KeyboardInterrupt  # so that workers and checkpoints are cleaned up as on Ctrl-C


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 some benchmark runs failed, 2 error, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _sigterm) if args.command != "train" else None
    try:
        return args.func(args)
    except KeyboardInterrupt:  # first: OptimizationInterrupted is also an IceeBoError
        print("icee-bo: interrupted", file=sys.stderr)
        return 130
    except (IceeBoError, ValueError) as e:
        print(f"icee-bo: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        where = f" {e.filename}" if getattr(e, "filename", None) else ""
        print(f"icee-bo: error:{where}: {e.strerror or e}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
