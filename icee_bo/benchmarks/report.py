"""Summaries and plots of benchmark records (``runs.jsonl``)."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from icee_bo.core import registry
from icee_bo.errors import InputError

__all__ = ["summarize", "summary_markdown", "plot_regret", "face_distance", "BUDGETS"]

BUDGETS = (10, 25, 50, 100)


def face_distance(U: np.ndarray) -> np.ndarray:
    """``(N,)``: each unit-cube row's distance to the cube's nearest face per coordinate, ``min(u, 1 - u)``
    averaged over the columns (0.25 for a uniform random point) of ``U`` ``(N, d)``."""
    return np.minimum(U, 1 - U).mean(-1)


def _at(curve: list[float], b: int) -> float:
    return float(curve[min(b, len(curve)) - 1])


def summarize(records: list[dict], budgets=BUDGETS) -> dict:
    """Per method: mean normalised regret (± s.e.), mean scale-free regret and mean rank at
    each budget; median decision time per step; median total decision time per run.

    Ranks are taken per (task, seed) among the methods that ran it (ties share the mean
    rank) on the normalised regret at each budget.
    """
    ok = [r for r in records if r.get("status") == "ok"]
    max_len = max((len(r["regret"]) for r in ok), default=0)
    budgets = [b for b in budgets if b <= max_len] or ([max_len] if max_len else [])
    by_method = defaultdict(list)
    for r in ok:
        by_method[r["method"]].append(r)
    groups = defaultdict(dict)
    for r in ok:
        groups[(r["task"], r["seed"])][r["method"]] = r
    ranks = defaultdict(lambda: defaultdict(list))
    for g in groups.values():
        for b in budgets:
            names = list(g)
            vals = np.array([_at(g[m]["regret"], b) for m in names])
            order = vals.argsort(kind="stable")
            rk = np.empty(len(vals))
            rk[order] = np.arange(1, len(vals) + 1)
            for v in np.unique(vals):  # ties share the mean rank
                rk[vals == v] = rk[vals == v].mean()
            for m, x in zip(names, rk):
                ranks[m][b].append(float(x))
    out = {"budgets": budgets, "methods": {}, "failed": sum(r.get("status") != "ok" for r in records)}
    for m, rs in sorted(by_method.items()):
        row = {"runs": len(rs)}
        for b in budgets:
            reg = np.array([_at(r["regret"], b) for r in rs])
            sf = np.array([_at(r["scale_free"], b) for r in rs])
            row[b] = {"regret": float(reg.mean()), "se": float(reg.std(ddof=1) / math.sqrt(len(reg))) if len(reg) > 1 else 0.0,
                      "scale_free": float(sf.mean()), "rank": float(np.mean(ranks[m][b]))}
        steps = np.concatenate([np.asarray(r["step_times"][len(r.get("initial_indices", [0])):]) for r in rs])
        row["median_step_s"] = float(np.median(steps)) if steps.size else float("nan")
        row["median_run_decision_s"] = float(np.median([r["decision_time"] for r in rs]))
        out["methods"][m] = row
    return out


def summary_markdown(summary: dict, title: str = "") -> str:
    """A markdown table of :func:`summarize`'s output."""
    budgets = summary["budgets"]
    head = ["method", "runs"] + [f"regret@{b}" for b in budgets] + [f"scale-free@{b}" for b in budgets] + \
           [f"rank@{b}" for b in budgets] + ["median s/step", "median decision s/run"]
    lines = ([f"### {title}", ""] if title else []) + ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, row in summary["methods"].items():
        cells = [m, str(row["runs"])]
        cells += [f"{row[b]['regret']:.4f} ± {row[b]['se']:.4f}" for b in budgets]
        cells += [f"{row[b]['scale_free']:.4f}" for b in budgets]
        cells += [f"{row[b]['rank']:.2f}" for b in budgets]
        cells += [f"{row['median_step_s']:.4g}", f"{row['median_run_decision_s']:.3g}"]
        lines.append("| " + " | ".join(cells) + " |")
    if summary.get("failed"):
        lines += ["", f"{summary['failed']} run(s) failed; see runs.jsonl."]
    return "\n".join(lines) + "\n"


# one colour per method in every plot (the registry's; methods without one are coloured by order)
METHOD_COLORS = {name: m.color for name, m in registry.METHODS.items() if m.color is not None}
FLOOR = 1e-6  # regret is drawn on a log scale; values below this are drawn at it


def plot_regret(records: list[dict], path: str | Path, title: str = "", metric: str | None = None) -> None:
    """Two panels: mean regret against evaluations, and against cumulative decision time
    (log scales), one line per method in its fixed colour, with a ±1 s.e. band.

    Args:
        records: run records; path: the PNG to write; title: its title (name the suite,
            dimension and variant).
        metric: ``"regret"`` (normalised) or ``"scale_free"`` (fraction of the pool better
            than the best found). Default: scale-free where normalised regret is uninformative
            (the FCNet tables, or every method's final mean below 1e-3).

    Raises:
        InputError: there is no successful run to plot.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in records if r.get("status") == "ok" and "regret" in r]
    if not ok:
        raise InputError(f"no successful runs to plot for {title or path!s}")
    by = defaultdict(list)
    for r in ok:
        by[r["method"]].append(r)
    if metric is None:
        finals = [np.mean([r["regret"][-1] for r in rs]) for rs in by.values()]
        metric = "scale_free" if ok[0].get("suite") == "fcnet" or max(finals) < 1e-3 else "regret"
    label = {"regret": "mean normalised regret", "scale_free": "mean scale-free regret (fraction of pool better)"}[metric]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for k, (m, rs) in enumerate(sorted(by.items())):
        color = METHOD_COLORS.get(m, f"C{k % 10}")
        T = min(len(r[metric]) for r in rs)
        reg = np.array([r[metric][:T] for r in rs])
        mean = reg.mean(0)
        se = reg.std(0, ddof=1) / math.sqrt(len(rs)) if len(rs) > 1 else np.zeros(T)
        x = np.arange(1, T + 1)
        a1.plot(x, np.maximum(mean, FLOOR), label=f"{m} (n={len(rs)})", color=color)
        a1.fill_between(x, np.maximum(mean - se, FLOOR), np.maximum(mean + se, FLOOR), alpha=0.2, color=color,
                        label="±1 s.e." if k == 0 else None)
        ct = np.median(np.array([np.cumsum(r["step_times"][:T]) for r in rs]), 0)
        a2.plot(np.maximum(ct, 1e-5), np.maximum(mean, FLOOR), label=m, color=color)
    for a in (a1, a2):
        a.set_yscale("log")
        a.set_ylabel(label)
        a.axhline(FLOOR, ls=":", color="0.5", lw=1)
        a.text(0.01, FLOOR, f" floor {FLOOR:g}", transform=a.get_yaxis_transform(), va="bottom", fontsize=7, color="0.4")
        a.grid(alpha=0.3)
    a1.set_xlabel("evaluations")
    a2.set_xlabel("cumulative decision time (s, median over runs)")
    a2.set_xscale("log")
    a1.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
