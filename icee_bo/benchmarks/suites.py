"""Benchmark suites: each task is a finite candidate pool with known true values.

Suites:

* ``gp-prior``: functions drawn from the package's GP prior at a fixed d and N, in
  distribution (``variant="in"``) or shifted (``short-ls``, ``long-ls``, ``noisy``).
* ``synthetic``: BoTorch's test functions evaluated on random (or Sobol) candidates
  inside their bounds, at 2-8 dimensions; ``synthetic-wide``: those of a free dimension at 10-16.
* ``hpobench`` / ``fcnet`` / ``nasbench201``: exhaustive HPO and NAS tables; ``--noisy``
  variants draw one seed per evaluation.
* ``sklearn-grids``: ten scikit-learn hyperparameter grids (507-1,728 configurations, 3-5 columns)
  scored by 5-fold cross-validation, committed as JSON; ``--noisy`` draws one fold per evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import torch

from icee_bo.benchmarks.names import GP_VARIANTS, SUITES, SYNTHETIC, SYNTHETIC_WIDE
from icee_bo.priors import GPPriorConfig, sample_gp_tasks
from icee_bo.errors import InputError

__all__ = ["Task", "SUITES", "GP_VARIANTS", "OUTPUT_TRANSFORMS", "SYNTHETIC", "build_tasks", "make_task"]

def _log_transform(f: np.ndarray) -> np.ndarray:
    lo, span = f.min(), f.max() - f.min()
    return np.log(f - lo + 0.01 * span)  # stretches the region near the minimum by up to 100x


def _power_transform(f: np.ndarray) -> np.ndarray:
    lo, span = f.min(), f.max() - f.min()
    return ((f - lo) / span) ** 4  # squeezes everything near the minimum together


# increasing maps of the "in" functions: the optimiser sees the transformed values, while regret is
# measured on the original ones, so each table is directly comparable with the "in" table
OUTPUT_TRANSFORMS = {"log": _log_transform, "power": _power_transform}

@dataclass
class Task:
    """One optimisation problem over a finite pool.

    Attributes:
        suite, name: identifiers; ``name`` is unique within its suite.
        X: ``(N, d)`` candidates in the problem's own units.
        values: ``(N,)`` true objective (lower is better), for regret.
        observe: ``(index, rng) -> observed value`` (noise, or a table seed draw).
        hyper: the true GP hyperparameters (gp-prior tasks only; for the oracle methods).
        design_key: the name whose initial design this task shares (default ``name``): a
            transformed copy of a task starts from the same points as the original.
        categorical: positions of the columns of unordered choices (passed to ``minimize``).
    """

    suite: str
    name: str
    X: np.ndarray
    values: np.ndarray
    observe: Callable[[int, np.random.Generator], float]
    hyper: object = None
    design_key: str | None = None
    categorical: tuple[int, ...] = ()


def _exact(values: np.ndarray):
    return lambda i, rng: float(values[i])


def _gp_task(d: int, n: int, k: int, variant: str) -> Task:
    if variant not in GP_VARIANTS:
        raise InputError(f"Unknown gp-prior variant {variant!r}; valid variants are {sorted(GP_VARIANTS)}")
    cfg = replace(GPPriorConfig(d_min=d, d_max=d, pad_to=max(d, 1), designs=("uniform",)), **GP_VARIANTS[variant])
    gen = torch.Generator().manual_seed(10_000_019 * d + 7919 * k + n)  # disjoint from training streams
    # (the "log" and "power" variants draw exactly the "in" functions: their prior settings are equal)
    tb = sample_gp_tasks(cfg, 1, n, gen)
    X, f = tb.x[0].double().numpy(), tb.f[0].double().numpy()
    noise = float(tb.noise_std[0])
    observe = _exact(f)
    if noise > 0:
        observe = lambda i, rng, f=f, s=noise: float(f[i] + s * rng.standard_normal())
    if variant in OUTPUT_TRANSFORMS:
        observe = _exact(OUTPUT_TRANSFORMS[variant](f))
        return Task("gp-prior", f"gp-{variant}-d{d}-n{n}-f{k}", X, f, observe,  # no oracle: y is not a GP draw
                    design_key=f"gp-in-d{d}-n{n}-f{k}")
    from icee_bo.baselines.oracle import GPHyperparameters

    hyper = GPHyperparameters(x=X, lengthscale=tb.lengthscale[0, :d].numpy(), outputscale=float(tb.outputscale[0]),
                              noise_std=noise, kernel=int(tb.kernel[0]))
    return Task("gp-prior", f"gp-{variant}-d{d}-n{n}-f{k}", X, f, observe, hyper)


def _synthetic_task(name: str, dim: int | None, n: int, design: str, k: int) -> Task:
    from botorch import test_functions as tf

    if name not in SYNTHETIC and name not in SYNTHETIC_WIDE:
        raise InputError(f"Unknown synthetic function {name!r}; valid names are {sorted({*SYNTHETIC, *SYNTHETIC_WIDE})}")
    fn = getattr(tf, name)(dim=dim) if dim is not None else getattr(tf, name)()
    lo, hi = fn.bounds[0].double().numpy(), fn.bounds[1].double().numpy()
    rng = np.random.default_rng(1_000_003 * k + 17 * n + (dim or fn.dim))
    if design == "sobol":
        u = torch.quasirandom.SobolEngine(fn.dim, scramble=True, seed=int(rng.integers(2**31))).draw(n).double().numpy()
    elif design == "random":
        u = rng.random((n, fn.dim))
    elif design == "grid":  # a full factorial lattice, levels spanning each bound, as a hyperparameter grid is
        levels = round(n ** (1 / fn.dim))
        if levels ** fn.dim != n or levels < 2:
            raise InputError(f"design 'grid' needs n = L^d candidates with L >= 2 levels per column; got n={n} for "
                             f"{name} in d={fn.dim} (nearest: {max(levels, 2) ** fn.dim})")
        axes = np.meshgrid(*[np.linspace(0.0, 1.0, levels)] * fn.dim, indexing="ij")
        u = np.stack([a.ravel() for a in axes], axis=1)
    else:
        raise InputError(f"Unknown design {design!r}; valid designs are ['random', 'sobol', 'grid']")
    X = lo + u * (hi - lo)
    with torch.no_grad():
        values = fn.evaluate_true(torch.as_tensor(X)).double().numpy()
    return Task("synthetic", f"{name}{'' if dim is None else dim}-n{n}-{design}-s{k}", X, values, _exact(values))


def _relabelled(X: np.ndarray, categorical: np.ndarray, order: int) -> np.ndarray:
    """``X`` with each categorical column's level codes ``0..L-1`` permuted, the permutations drawn from ``order``."""
    X = X.copy()
    rng = np.random.default_rng([order, 4242])
    for j in np.nonzero(categorical)[0]:
        codes = X[:, j].astype(np.int64)
        X[:, j] = rng.permutation(int(codes.max()) + 1)[codes]
    return X


def _hpo_task(benchmark: str, dataset: str, noisy: bool, level_order: int = 0, nominal=()) -> Task:
    from icee_bo.benchmarks.hpo_tables import load_table

    t = load_table(benchmark, dataset)
    categorical = t.categorical.copy()
    for name in nominal:  # an ordered column declared categorical: its levels become codes 0..L-1
        if name not in t.params:
            raise InputError(f"{dataset} has no column {name!r}; its columns are {t.params}")
        j = t.params.index(name)
        categorical[j] = True
    X = t.X.copy()
    for j in np.nonzero(categorical & ~t.categorical)[0]:
        X[:, j] = np.unique(X[:, j], return_inverse=True)[1]
    X = X if level_order == 0 else _relabelled(X, categorical, level_order)
    observe = _exact(t.mean)
    if noisy:
        def observe(i, rng, s=t.samples):
            row = s[i][~np.isnan(s[i])]  # the seeds this configuration has
            return float(row[rng.integers(len(row))])
    name = f"{dataset}{'-noisy' if noisy else ''}"
    label = name + "".join(f"-{c}-nominal" for c in nominal) + (f"-order{level_order}" if level_order else "")
    return Task(benchmark, label, X, t.mean, observe, design_key=name,
                categorical=tuple(int(j) for j in np.nonzero(categorical)[0]))


def make_task(spec: dict) -> Task:
    """Rebuild a task from its JSON-able spec (as produced by :func:`build_tasks`)."""
    kind = spec["kind"]
    if kind == "gp":
        return _gp_task(spec["d"], spec["n"], spec["k"], spec["variant"])
    if kind == "synthetic":
        return _synthetic_task(spec["name"], spec["dim"], spec["n"], spec["design"], spec["k"])
    if kind == "hpo":
        return _hpo_task(spec["benchmark"], spec["dataset"], spec["noisy"], spec.get("level_order", 0),
                         tuple(spec.get("nominal", ())))
    raise InputError(f"Unknown task kind {kind!r}")


def build_tasks(suite: str, dims=(2,), n: int = 1024, count: int = 50, variant: str = "in",
                functions=None, design: str = "random", datasets=None, noisy: bool = False,
                standard_dims_only: bool = False, level_orders=(0,), nominal=None) -> list[dict]:
    """Task specs of one suite.

    Args:
        suite: one of :data:`SUITES`.
        dims, n, count, variant: ``gp-prior``: dimensions, candidates, functions per d, variant.
        functions, design, n: ``synthetic`` and ``synthetic-wide``: function names (default all), candidate
            design. Each function runs at the dimensions listed in :data:`SYNTHETIC` (``SYNTHETIC_WIDE``).
        standard_dims_only: ``synthetic``: only each function's standard (first-listed) dimension.
        datasets, noisy: ``hpobench``/``fcnet``/``nasbench201``/``sklearn-grids``: dataset names (default all),
            noisy variant (one table seed, or one cross-validation fold, per evaluation).
        level_orders: tables: one task per dataset and order; ``0`` keeps the table's own order of each
            categorical column's levels, ``k > 0`` relabels them by permutations drawn from ``k`` (the
            same rows and values: a method that reads categories as labels decides alike on every order).
        nominal: tables: ``{dataset: [column, ...]}``, ordered columns to declare categorical (so that, relabelled,
            they are unordered labels of as many levels as the column has values).

    Raises:
        ValueError: unknown suite, function, variant or dataset, naming the valid ones.

    Example:
        >>> from icee_bo.benchmarks import build_tasks, make_task
        >>> specs = build_tasks("gp-prior", dims=(2,), n=128, count=3)
        >>> make_task(specs[0]).X.shape
        (128, 2)
    """
    if suite not in SUITES:
        raise InputError(f"Unknown suite {suite!r}; valid suites are {list(SUITES)}")
    if suite == "gp-prior":
        if variant not in GP_VARIANTS:
            raise InputError(f"Unknown gp-prior variant {variant!r}; valid variants are {sorted(GP_VARIANTS)}")
        for d in dims:
            if not 1 <= d <= 16:
                raise InputError(f"gp-prior dimensions must be in [1, 16], got {d}")
        return [{"kind": "gp", "d": int(d), "n": int(n), "k": k, "variant": variant} for d in dims for k in range(count)]
    if suite in ("synthetic", "synthetic-wide"):
        table = SYNTHETIC if suite == "synthetic" else SYNTHETIC_WIDE
        names = list(functions) if functions else list(table)
        bad = [f for f in names if f not in table]
        if bad:
            raise InputError(f"Unknown {suite} function(s) {bad}; valid names are {sorted(table)}")
        out = []
        for name in names:
            for dim in table[name][:1] if standard_dims_only else table[name]:
                out.append({"kind": "synthetic", "name": name, "dim": dim, "n": int(n), "design": design, "k": 0})
        return out
    from icee_bo.benchmarks.hpo_tables import dataset_names

    valid = dataset_names(suite)
    names = list(datasets) if datasets else valid
    bad = [d for d in names if d not in valid]
    if bad:
        raise InputError(f"Unknown {suite} dataset(s) {bad}; valid names are {valid}")
    nominal = nominal or {}
    return [{"kind": "hpo", "benchmark": suite, "dataset": d, "noisy": bool(noisy), **({"level_order": int(k)} if k else {}),
             **({"nominal": list(nominal[d])} if nominal.get(d) else {})}
            for d in names for k in level_orders]
