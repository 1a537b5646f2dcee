"""Make the ``sklearn-grids`` suite's tables: scikit-learn hyperparameter grids scored by cross-validation.

    python benchmarks/make_sklearn_grids.py [--only NAME ...] [--list]

Each table is a full grid over 3-5 hyperparameters of one estimator on one dataset that scikit-learn ships
(or generates), 500-1,800 configurations, every one scored by K-fold cross-validation (shuffled, seed 0). It is
the kind of problem the users tune: few levels per column, log-spaced numbers, a categorical or boolean column,
plateaus and ties (accuracy on a few hundred rows takes few values), irrelevant columns.

A table is written as plain JSON to ``icee_bo/benchmarks/data/sklearn_grids/<name>.json``: the grid's
parameters and levels and, for every configuration (``itertools.product`` order of the levels), its loss on each
fold (``1 - accuracy`` for classifiers, ``1 - R^2`` for regressors; lower is better). The suite reads these files
only, so running it needs no scikit-learn; remaking them needs it (any recent version; the one used is recorded
in each file). Single-threaded: ``OMP_NUM_THREADS=1`` is set before scikit-learn loads.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "icee_bo" / "benchmarks" / "data" / "sklearn_grids"
FOLDS = 5


def _log(a, b, n):
    return [float(f"{v:.4g}") for v in np.logspace(a, b, n)]


def _grids() -> dict:
    """name -> (dataset, task, estimator factory(params) -> estimator, {param: levels})."""
    from sklearn.ensemble import ExtraTreesClassifier, HistGradientBoostingClassifier
    from sklearn.kernel_ridge import KernelRidge
    from sklearn.linear_model import ElasticNet, SGDClassifier
    from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor
    from sklearn.tree import DecisionTreeRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import MinMaxScaler, RobustScaler, StandardScaler
    from sklearn.svm import SVC, SVR

    scalers = {"standard": StandardScaler, "minmax": MinMaxScaler, "robust": RobustScaler}

    def svc(p):
        cw = None if p["class_weight"] == "none" else p["class_weight"]
        return make_pipeline(scalers[p["scaler"]](), SVC(C=p["C"], gamma=p["gamma"], class_weight=cw))

    def knn(p):
        model = KNeighborsRegressor(n_neighbors=p["n_neighbors"], weights=p["weights"], p=p["p"])
        return model if p["scaler"] == "none" else make_pipeline(scalers[p["scaler"]](), model)

    def sgd(p):
        return make_pipeline(StandardScaler(), SGDClassifier(
            loss=p["loss"], penalty="elasticnet", alpha=p["alpha"], l1_ratio=p["l1_ratio"], average=p["average"],
            max_iter=p["max_iter"], random_state=0))

    def knn_metric(p):
        model = KNeighborsClassifier(n_neighbors=p["n_neighbors"], weights=p["weights"], metric=p["metric"])
        return model if p["scaler"] == "none" else make_pipeline(scalers[p["scaler"]](), model)

    def svc_kernel(p):
        return make_pipeline(scalers[p["scaler"]](), SVC(kernel=p["kernel"], C=p["C"], gamma=p["gamma"]))

    def sgd_penalty(p):
        penalty = None if p["penalty"] == "none" else p["penalty"]
        return make_pipeline(StandardScaler(), SGDClassifier(loss=p["loss"], penalty=penalty, alpha=p["alpha"],
                                                             max_iter=p["max_iter"], random_state=0))

    return {
        "svc-breast-cancer": ("breast_cancer", "classification", svc, {
            "C": _log(-2, 4, 16), "gamma": _log(-5, 1, 16), "class_weight": ["none", "balanced"],
            "scaler": ["standard", "minmax", "robust"]}),
        "hgb-breast-cancer": ("breast_cancer", "classification", lambda p: HistGradientBoostingClassifier(
            early_stopping=False, random_state=0, **p), {
            "learning_rate": [0.01, 0.03, 0.1, 0.3, 1.0], "max_iter": [25, 50, 100], "max_leaf_nodes": [3, 7, 15, 31],
            "min_samples_leaf": [2, 5, 10, 20, 50], "l2_regularization": [0.0, 0.01, 0.1, 1.0, 10.0]}),
        "knn-diabetes": ("diabetes", "regression", knn, {
            "n_neighbors": list(range(1, 49)), "weights": ["uniform", "distance"], "p": [1, 2],
            "scaler": ["none", "standard", "minmax"]}),
        "sgd-digits": ("digits", "classification", sgd, {
            "alpha": _log(-6, 0, 13), "l1_ratio": [0.0, 0.15, 0.5, 0.85, 1.0],
            "loss": ["hinge", "log_loss", "modified_huber"], "average": [False, True], "max_iter": [5, 15, 40]}),
        "extratrees-make-classification": ("make_classification", "classification", lambda p: ExtraTreesClassifier(
            random_state=0, **p), {
            "n_estimators": [10, 25, 50], "max_depth": [2, 3, 4, 6, 8, 12, 16, 32],
            "max_features": [0.1, 0.25, 0.5, 0.75, 1.0], "min_samples_leaf": [1, 2, 4, 8, 16],
            "criterion": ["gini", "entropy"]}),
        "krr-friedman1": ("make_friedman1", "regression", lambda p: make_pipeline(StandardScaler(), KernelRidge(**p)), {
            "alpha": _log(-4, 2, 13), "gamma": _log(-4, 1, 13), "kernel": ["rbf", "laplacian", "poly"]}),
        # the grids below each have a categorical column of four unordered levels (the suite sklearn-grids-cat4)
        "knn-metric-wine": ("wine", "classification", knn_metric, {
            "n_neighbors": list(range(1, 31)), "weights": ["uniform", "distance"],
            "metric": ["euclidean", "manhattan", "chebyshev", "cosine"], "scaler": ["none", "standard", "minmax"]}),
        "svc-kernel-wine": ("wine", "classification", svc_kernel, {
            "kernel": ["linear", "poly", "rbf", "sigmoid"], "C": _log(-2, 3, 12), "gamma": _log(-4, 1, 12),
            "scaler": ["standard", "minmax", "robust"]}),
        "sgd-penalty-wine": ("wine", "classification", sgd_penalty, {
            "loss": ["hinge", "log_loss", "modified_huber", "squared_hinge"], "penalty": ["l2", "l1", "elasticnet", "none"],
            "alpha": _log(-6, 0, 13), "max_iter": [5, 15, 40]}),
        "tree-criterion-diabetes": ("diabetes", "regression", lambda p: DecisionTreeRegressor(random_state=0, **p), {
            "criterion": ["squared_error", "friedman_mse", "absolute_error", "poisson"],
            "max_depth": [1, 2, 3, 4, 6, 8, 12, 16], "min_samples_leaf": [1, 2, 5, 10, 20, 50],
            "max_features": [0.25, 0.5, 0.75, 1.0]}),
        # two numeric hyperparameters each (the suite sklearn-grids-d2): the 2-column grids a user tunes by hand
        "svc-rbf-breast-cancer-2d": ("breast_cancer", "classification", lambda p: make_pipeline(
            StandardScaler(), SVC(C=p["C"], gamma=p["gamma"])), {"C": _log(-2, 4, 24), "gamma": _log(-5, 1, 24)}),
        "krr-rbf-friedman1-2d": ("make_friedman1", "regression", lambda p: make_pipeline(
            StandardScaler(), KernelRidge(kernel="rbf", **p)), {"alpha": _log(-4, 2, 24), "gamma": _log(-4, 1, 24)}),
        "svr-diabetes-2d": ("diabetes", "regression", lambda p: make_pipeline(StandardScaler(), SVR(**p)), {
            "C": _log(-1, 4, 24), "epsilon": _log(0, 2.2, 16)}),
        "tree-diabetes-2d": ("diabetes", "regression", lambda p: DecisionTreeRegressor(random_state=0, **p), {
            "max_depth": list(range(1, 21)), "min_samples_leaf": sorted({int(round(v)) for v in np.logspace(0, 2, 30)})}),
        "knn-friedman1-2d": ("make_friedman1", "regression", lambda p: make_pipeline(
            StandardScaler(), KNeighborsRegressor(**p)), {"n_neighbors": list(range(1, 41)),
                                                          "p": [1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0]}),
        "elasticnet-diabetes-2d": ("diabetes", "regression", lambda p: make_pipeline(
            StandardScaler(), ElasticNet(max_iter=5000, **p)), {
            "alpha": _log(-4, 1, 32), "l1_ratio": [0.01, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0]}),
    }


def _dataset(name: str):
    from sklearn import datasets

    if name == "make_classification":
        return datasets.make_classification(n_samples=600, n_features=20, n_informative=6, n_redundant=4,
                                            flip_y=0.05, random_state=0)
    if name == "make_friedman1":
        return datasets.make_friedman1(n_samples=400, noise=1.0, random_state=0)
    return getattr(datasets, f"load_{name}")(return_X_y=True)


def fold_losses(spec, config: dict, data=None) -> list[float]:
    """One configuration's loss on each cross-validation fold (``data``: the dataset's ``(X, y)``, to reuse)."""
    from sklearn.model_selection import KFold, StratifiedKFold, cross_val_score

    dataset, task, factory, _ = spec
    X, y = data if data is not None else _dataset(dataset)
    cv = (StratifiedKFold if task == "classification" else KFold)(FOLDS, shuffle=True, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence warnings of the cheap settings are part of the landscape
        scores = cross_val_score(factory(config), X, y, cv=cv, scoring="accuracy" if task == "classification" else "r2",
                                 error_score="raise")
    return [float(f"{1.0 - s:.6g}") for s in scores]


def make_table(name: str, spec) -> dict:
    """Score every configuration of one grid; returns the JSON-able table."""
    import sklearn

    dataset, task, _, grid = spec
    data = _dataset(dataset)
    params = list(grid)
    losses = [fold_losses(spec, dict(zip(params, levels)), data)
              for levels in itertools.product(*(grid[p] for p in params))]
    return {"name": name, "dataset": dataset, "task": task,
            "loss": "1 - accuracy" if task == "classification" else "1 - R^2",
            "cv": f"{'Stratified' if task == 'classification' else ''}KFold({FOLDS}, shuffle=True, random_state=0)",
            "sklearn": sklearn.__version__, "params": params, "choices": [grid[p] for p in params],
            "losses": losses}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="grid names (default: all)")
    ap.add_argument("--list", action="store_true", help="list the grids and their sizes")
    args = ap.parse_args(argv)
    grids = _grids()
    if args.list:
        for name, (_, _, _, grid) in grids.items():
            print(name, int(np.prod([len(v) for v in grid.values()])), {k: len(v) for k, v in grid.items()})
        return 0
    bad = sorted(set(args.only or ()) - set(grids))
    if bad:
        sys.exit(f"unknown grid(s) {bad}; valid: {sorted(grids)}")
    OUT.mkdir(parents=True, exist_ok=True)
    for name in args.only or grids:
        t0 = time.time()
        table = make_table(name, grids[name])
        (OUT / f"{name}.json").write_text(json.dumps(table, separators=(",", ":")) + "\n")
        best = min(np.mean(r) for r in table["losses"])
        print(f"{name}: {len(table['losses'])} configurations, best mean loss {best:.4f}, {time.time() - t0:.0f} s",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
