"""The one proposer registry: settings <-> proposer, and the benchmark methods by name.

:data:`PROPOSERS` names every proposer class the package can rebuild ("module:attribute", so
that BoTorch and Optuna are imported only when one of theirs is built). :func:`settings_of`
saves every constructor parameter of a proposer (read from the attribute of the same name, as
scikit-learn does), and :func:`proposer_from_settings` builds it again, so a saved
``GPUCB(beta=3)`` or ``GPThompson(max_joint=512)`` comes back with its settings.

:data:`METHODS` is the benchmark runner's table (``icee_bo.benchmarks.runner``) and the
report's colours (``icee_bo.benchmarks.report``): a method name is a class and its parameters.
This is the only module that names concrete proposers; the ask/tell core and the campaign
reach them through it, and proposers never import it.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field

from icee_bo.core.params import json_scalar
from icee_bo.errors import InputError

__all__ = ["PROPOSERS", "METHODS", "Method", "proposer_class", "settings_of", "proposer_from_settings",
           "make_method", "default_proposer"]

PROPOSERS = {
    "Optimizer": "icee_bo.optimizer:Optimizer",
    "RandomSearch": "icee_bo.baselines.random_search:RandomSearch",
    "GPEI": "icee_bo.baselines.gp:GPEI",
    "GPPI": "icee_bo.baselines.gp:GPPI",
    "GPUCB": "icee_bo.baselines.gp:GPUCB",
    "GPThompson": "icee_bo.baselines.gp:GPThompson",
    "TPE": "icee_bo.baselines.tpe:TPE",
    "OracleGP": "icee_bo.baselines.oracle:OracleGP",  # needs a task's true hyperparameters: never from a file
}
DEFAULT = "Optimizer"  # the proposer of a campaign given none: the shipped ICEE model


@dataclass(frozen=True)
class Method:
    """A benchmark method: a proposer class, its parameters, and its colour in plots (None: by order)."""

    cls: str
    params: dict = field(default_factory=dict)
    color: str | None = None


def _icee(mode: str, color: str | None = None, **params) -> Method:
    return Method("Optimizer", {"mode": mode, **params}, color)


METHODS: dict[str, Method] = {
    "icee-greedy": _icee("greedy", "C0"),
    "icee-sample": _icee("sample", "C9"),
    "icee-greedy-pi": _icee("greedy", "C0", acquisition="pi"),
    "icee-greedy-ei": _icee("greedy", "C6", acquisition="ei"),
    "icee-sample-pi": _icee("sample", "C9", acquisition="pi"),
    "icee-sample-ei": _icee("sample", "C8", acquisition="ei"),
    "icee-greedy-pred-pi": _icee("greedy", acquisition="pred-pi"),  # from the predictive bar distribution
    "icee-greedy-pred-ei": _icee("greedy", acquisition="pred-ei"),
    "icee-greedy-pred-ucb": _icee("greedy", acquisition="pred-ucb"),
    "icee-greedy-fast": _icee("greedy", shortlist="auto"),  # the cascade
    "icee-greedy-exact": _icee("greedy", shortlist=None),  # the full model on every candidate
    "gp-ei": Method("GPEI", color="C1"),
    "gp-pi": Method("GPPI", color="C5"),
    "gp-ucb": Method("GPUCB", color="C4"),
    "gp-ts": Method("GPThompson", color="C7"),
    "tpe": Method("TPE"),
    "random": Method("RandomSearch", color="0.45"),
    "oracle-pi": Method("OracleGP", {"rule": "pi"}, "C2"),
    "oracle-ei": Method("OracleGP", {"rule": "ei"}, "C3"),
    "oracle-ucb": Method("OracleGP", {"rule": "ucb"}, "C8"),
    "oracle-ts": Method("OracleGP", {"rule": "ts"}, "C5"),
}


def proposer_class(name: str):
    """The class registered as ``name`` (imported on first use).

    Raises:
        InputError: an unknown name.
    """
    if name not in PROPOSERS:
        raise InputError(f"proposer class {name!r} is not registered; known: {sorted(PROPOSERS)}")
    module, attr = PROPOSERS[name].split(":")
    return getattr(importlib.import_module(module), attr)


def _constructor_params(cls) -> list[str]:
    sig = inspect.signature(cls.__init__)
    return [p.name for p in list(sig.parameters.values())[1:] if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def _icee_settings(opt, params: dict) -> dict:
    """An ICEE optimiser's model as its folder and SHA-256, and its device."""
    params["model"] = opt.model_path  # None: the shipped default (or a model object, caught by the digest)
    params["device"] = opt.device
    return {"model_sha256": opt.digest()}


def settings_of(proposer) -> dict:
    """What :func:`proposer_from_settings` needs to rebuild ``proposer``, and to check it:
    ``{"name", "class", "params"}`` (``params`` None when a parameter cannot be saved, or for
    a class that is not registered), plus ``model_sha256`` for an ICEE optimiser."""
    cls = type(proposer).__name__
    out = {"name": str(getattr(proposer, "name", cls)), "class": cls, "params": None}
    if cls not in PROPOSERS or proposer_class(cls) is not type(proposer):
        return out
    params = {p: getattr(proposer, p, None) for p in _constructor_params(type(proposer))}
    if cls == "Optimizer":
        out.update(_icee_settings(proposer, params))
    if all(json_scalar(v) for v in params.values()):
        out["params"] = params
    return out


def _legacy_params(settings: dict) -> dict:
    """The parameters of a file written before settings had ``params`` (ICEE: mode, batch, ...)."""
    if settings.get("class") != "Optimizer":
        return {}
    return {"model": settings.get("model_path"), "mode": settings.get("mode", "greedy"),
            "batch": settings.get("batch", "sample"), "acquisition": settings.get("acquisition"),
            "shortlist": settings.get("shortlist")}


def proposer_from_settings(settings: dict):
    """The proposer that :func:`settings_of` described, built with the same parameters.

    Raises:
        InputError: a class that is not registered or whose parameters were not saved, or (ICEE) a
            model whose SHA-256 is not the saved one (the checkpoint was replaced).
    """
    cls = settings.get("class")
    if cls not in PROPOSERS or cls == "OracleGP" or ("params" in settings and settings["params"] is None):
        raise InputError(f"settings.class {cls!r} cannot be rebuilt")
    params = settings["params"] if "params" in settings else _legacy_params(settings)
    opt = proposer_class(cls)(**params)
    if cls == "Optimizer" and opt.digest() != settings.get("model_sha256"):
        if params.get("model") is None:  # saved with the shipped default of its day
            from icee_bo.checkpoints import read_config, shipped_models

            same = [n for n in shipped_models() if read_config(n)["weights_sha256"] == settings.get("model_sha256")]
            hint = (f"; it was decided by the shipped model {same[0]!r}: load it with "
                    f"optimizer=Optimizer(model={same[0]!r}, ...)") if same else ""
            raise InputError("settings.model_sha256 is not the shipped default's: the default (its models or its "
                             "routing rules) changed since this campaign was saved; pass optimizer=Optimizer() to go "
                             f"on with today's default{hint}")
        raise InputError(f"settings.model_sha256 does not match the model at {params.get('model')!r} "
                         "(it was replaced)")
    return opt


def make_method(name: str, model: str | None = None, hyper=None):
    """The proposer of benchmark method ``name``: ``model`` is an ICEE checkpoint folder (None: the
    shipped model), ``hyper`` the true GP hyperparameters an ``oracle-*`` method needs.

    Raises:
        InputError: an unknown name (the message lists :data:`METHODS`), or an oracle without ``hyper``.
    """
    if name not in METHODS:
        raise InputError(f"Unknown method {name!r}; valid methods are {list(METHODS)}")
    m = METHODS[name]
    params = dict(m.params)
    if m.cls == "Optimizer":
        params["model"] = model
    if m.cls == "OracleGP":
        if hyper is None:
            raise InputError(f"{name} needs a gp-prior task (the true hyperparameters are known only there)")
        params["hyper"] = hyper
    return proposer_class(m.cls)(**params)


def default_proposer():
    """The proposer of a campaign given none: ``Optimizer()``, the shipped ICEE model."""
    return proposer_class(DEFAULT)()
