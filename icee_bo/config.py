"""Training configuration: frozen dataclasses, loaded from and written to TOML.

Every option is a typed field; unknown keys and out-of-range values are refused with
an error that names the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icee_bo.model import ModelConfig
from icee_bo.policies import PolicyConfig
from icee_bo.priors import GPPriorConfig
from icee_bo.errors import ConfigError

__all__ = ["TrainConfig", "OBJECTIVES", "WEIGHTINGS", "config_from_dict", "config_to_dict", "load_config", "dump_config"]

OBJECTIVES = ("dense", "sparse")
WEIGHTINGS = ("importance", "none")
TARGETS = ("sampled", "exact", "exact-latent")
# train_only: the parameters (name prefixes) a run trains, every other weight frozen at init_from's
TRAINED_PARTS = {"screen": ("screen.",), "candidates": ("cand_embed.", "cand_blocks.", "ln_out.", "head.", "bar_head.")}


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        prior, policy, model: the task prior, behaviour policies and architecture.
        objective: ``"dense"`` (every candidate's counterfactual improvement label, BCE)
            or ``"sparse"`` (the paper's one action per step, softmax likelihood).
        weighting: ``"importance"`` (U(a)/π(a), unbiased) or ``"none"`` (ICEE-biased);
            used by the sparse objective.
        targets: dense labels ``"sampled"`` (the outcome), ``"exact"`` (its exact posterior
            expectation under the task's true hyperparameters where known; see :mod:`icee_bo.data`) or
            ``"exact-latent"`` (on noisy tasks, of the latent function's improvement on the plug-in incumbent).
        ei_weight: weight of the EI head's loss (models with ``ei_head``).
        pred_weight: weight of the predictive head's cross-entropy (models with ``predictive_bars``).
        steps: optimiser steps.
        batch_size: tasks per step.
        prefixes: history lengths sampled per task per step.
        queries: candidates labelled per prefix (dense objective).
        n_range: candidates per task, drawn per step.
        t_max: longest history trained on.
        lr, warmup, min_lr_ratio, weight_decay, grad_clip: AdamW with linear warm-up
            and cosine decay to ``lr * min_lr_ratio``.
        seed: data and initialisation seed; step k's data is seeded from (seed, k).
        val_every, val_tasks, val_n, val_budget: validation on a fixed set of ``val_tasks``
            held-out tasks of ``val_n`` candidates: mean normalised regret over budgets
            5..``val_budget`` (:func:`icee_bo.training.validation_auc`).
        checkpoint_every_s: seconds between checkpoints.
        init_from: a model folder to start from (:func:`icee_bo.warm_start.warm_start`: its
            weights where the architectures agree), or ``""`` for a fresh initialisation.
        train_only: ``""`` (train every weight), ``"screen"``: train only the first-stage scorer,
            every other weight frozen at ``init_from``'s (the first stage reads a detached history
            encoding, so this is what joint training does to it, at a fraction of the cost), and
            validate the cascade (shortlist ``val_shortlist``) instead of the full path; or
            ``"candidates"``: train only the candidate path (:data:`TRAINED_PARTS`) on ``init_from``'s
            frozen history encoder, e.g. a narrower one (``model.candidate_width``).
        teacher: with ``train_only = "candidates"``, a model folder whose two outputs the candidate path
            learns on the same queries instead of the labels (the PI logit by squared error, log EI by Huber
            error with the teacher's targets floored 12 nats below each sequence's best, as the labels
            are); ``""``: the labels.
        teacher_top_weight: ``lambda >= 0``: each query's distillation error is weighted by ``1 + lambda Q p``, where ``p``
            is the softmax of the teacher's ranking output (log EI, or the PI logit) over the sequence's Q queries,
            normalised by ``1 + lambda``; so the queries a greedy decision would choose between weigh more. 0: uniform.
        val_shortlist: the cascade's shortlist in ``train_only = "screen"`` validation.
        screen_target: what the first stage learns: ``"labels"`` (the same targets as the full
            model) or ``"distill"`` (the full model's own two outputs on the same queries: the PI
            logit by squared error, log EI by Huber error; deterministic targets, and the ranking the
            cascade must reproduce).
    """

    prior: GPPriorConfig = field(default_factory=GPPriorConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    objective: str = "dense"
    weighting: str = "importance"
    targets: str = "sampled"
    ei_weight: float = 1.0
    pred_weight: float = 1.0
    steps: int = 20000
    batch_size: int = 32
    prefixes: int = 4
    queries: int = 128
    n_range: tuple[int, int] = (128, 320)
    t_max: int = 100
    lr: float = 1e-3
    warmup: int = 300
    min_lr_ratio: float = 0.05
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    seed: int = 0
    val_every: int = 500
    val_tasks: int = 256
    val_n: int = 256
    val_budget: int = 50
    checkpoint_every_s: float = 180.0
    init_from: str = ""
    train_only: str = ""
    teacher: str = ""
    teacher_top_weight: float = 0.0
    val_shortlist: int = 16
    screen_target: str = "labels"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigError(f"{f.name} must be finite, got {v}")
        if self.warmup > self.steps:
            raise ConfigError(f"warmup ({self.warmup}) must not exceed steps ({self.steps})")
        if self.targets not in TARGETS:
            raise ConfigError(f"targets must be one of {TARGETS}, got {self.targets!r}")
        for name in ("ei_weight", "pred_weight"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"{name} must be a finite number >= 0, got {getattr(self, name)}")
        if self.val_budget > self.val_n:
            raise ConfigError(f"val_budget ({self.val_budget}) must be <= val_n ({self.val_n})")
        if self.weighting not in WEIGHTINGS:
            raise ConfigError(f"weighting must be one of {WEIGHTINGS}, got {self.weighting!r}")
        for name in ("steps", "batch_size", "prefixes", "queries", "t_max", "val_every", "val_tasks", "val_n", "val_budget"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        lo, hi = self.n_range
        if not 2 <= lo <= hi:
            raise ConfigError(f"n_range must satisfy 2 <= low <= high, got {self.n_range}")
        if self.t_max >= lo:
            raise ConfigError(f"t_max must be < n_range[0] so a history never exhausts the candidates, got {self.t_max=}, {self.n_range=}")
        if not self.lr > 0 or not 0 <= self.min_lr_ratio <= 1 or self.warmup < 0:
            raise ConfigError(f"Need lr > 0, 0 <= min_lr_ratio <= 1, warmup >= 0; got {self.lr=}, {self.min_lr_ratio=}, {self.warmup=}")
        if self.grad_clip <= 0 or self.weight_decay < 0:
            raise ConfigError(f"Need grad_clip > 0 and weight_decay >= 0, got {self.grad_clip=}, {self.weight_decay=}")
        if self.train_only not in ("", *TRAINED_PARTS):
            raise ConfigError(f"train_only must be one of {('', *TRAINED_PARTS)}, got {self.train_only!r}")
        if self.train_only == "candidates" and not (self.init_from and self.objective == "dense"):
            raise ConfigError("train_only = 'candidates' needs init_from (the encoder it reads) and the dense objective")
        if self.teacher_top_weight < 0 or (self.teacher_top_weight and not self.teacher):
            raise ConfigError(f"teacher_top_weight must be >= 0 and needs a teacher, got {self.teacher_top_weight}")
        if self.teacher and self.train_only != "candidates":
            raise ConfigError("teacher needs train_only = 'candidates' (the part that learns the teacher's outputs)")
        if self.train_only == "screen" and not (self.model.screen and self.init_from and self.objective == "dense"):
            raise ConfigError("train_only = 'screen' needs model.screen = true, init_from and the dense objective")
        if self.screen_target not in ("labels", "distill"):
            raise ConfigError(f"screen_target must be 'labels' or 'distill', got {self.screen_target!r}")
        if self.screen_target == "distill" and self.train_only != "screen":
            raise ConfigError("screen_target = 'distill' needs train_only = 'screen' (a trained full model to copy)")
        if not 1 <= self.val_shortlist <= self.val_n:
            raise ConfigError(f"val_shortlist must be in [1, val_n={self.val_n}], got {self.val_shortlist}")
        if self.model.d_max != self.prior.pad_to:
            raise ConfigError(f"model.d_max ({self.model.d_max}) must equal prior.pad_to ({self.prior.pad_to})")
        if (self.model.score_rule == "logsigmoid") != (self.objective == "dense"):
            raise ConfigError(
                f"model.score_rule must be 'logsigmoid' for the dense objective and 'logit' for the sparse one, "
                f"got {self.model.score_rule=} with {self.objective=}"
            )


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Nested dataclass -> plain dict (tuples stay tuples; JSON writes them as lists)."""
    return dataclasses.asdict(cfg)


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return config_from_dict(tp, value, prefix=key + ".")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        if inner is None and len(args) != len(value):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}: {value!r}")
        return tuple(_convert(inner or a, v, key) for a, v in zip(args if inner is None else [inner] * len(value), value))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        return value
    return value


def config_from_dict(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build the dataclass ``cls`` from a nested dict, refusing unknown keys.

    Raises:
        ValueError: naming the offending key (``model.width``) and what was expected.
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"Unknown config key(s) {[prefix + k for k in unknown]}; valid keys are {sorted(prefix + n for n in names)}")
    kwargs = {k: _convert(hints[k], v, prefix + k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ValueError as e:  # the dataclasses' own checks
        raise ConfigError(f"{prefix.rstrip('.') or cls.__name__}: {e}") from None


def load_config(path: str | Path) -> TrainConfig:
    """Read a :class:`TrainConfig` from a TOML file (missing keys take their defaults)."""
    with open(path, "rb") as fh:
        return config_from_dict(TrainConfig, tomllib.load(fh))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"Cannot write {v!r} to TOML")


def dump_config(cfg: TrainConfig) -> str:
    """TOML text that :func:`load_config` reads back to an equal config."""
    data = config_to_dict(cfg)
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"
