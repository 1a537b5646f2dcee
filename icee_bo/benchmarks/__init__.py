"""Benchmarks: suites, runner, summaries, plots and the scale study.

Names are imported on first use, so ``import icee_bo.benchmarks.names`` (the CLI's help) stays
free of torch.
"""

import importlib

__all__ = [
    "METHODS", "SUITES", "SYNTHETIC", "GP_VARIANTS", "Task", "build_tasks", "make_task", "make_method",
    "initial_indices", "regret_curves", "run_one", "run_all", "read_records", "summarize", "summary_markdown",
    "plot_regret", "time_decisions", "growth_exponent",
]
_WHERE = {
    **dict.fromkeys(("plot_regret", "summarize", "summary_markdown"), "report"),
    **dict.fromkeys(("METHODS", "initial_indices", "make_method", "read_records", "regret_curves", "run_all",
                     "run_one"), "runner"),
    **dict.fromkeys(("growth_exponent", "time_decisions"), "scale"),
    **dict.fromkeys(("GP_VARIANTS", "SUITES", "SYNTHETIC"), "names"),
    **dict.fromkeys(("Task", "build_tasks", "make_task"), "suites"),
}


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module 'icee_bo.benchmarks' has no attribute {name!r}")
    return getattr(importlib.import_module(f"icee_bo.benchmarks.{_WHERE[name]}"), name)
