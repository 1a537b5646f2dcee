"""Every row of docs/bad_inputs.md, exercised: the input, and the error (or result) it gets."""

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from icee_bo import Campaign, EvaluationError, Optimizer
from icee_bo.baselines import RandomSearch
from icee_bo import training
from icee_bo.checkpoints import load_model, save_model
from icee_bo.config import config_from_dict, TrainConfig
from icee_bo.errors import CampaignFileError, CheckpointError, ConfigError, DecisionError, InputError
from icee_bo.optimizer import CallbackError, OptimizationInterrupted

X = np.random.default_rng(0).random((64, 2))
f = lambda x: float(((x - 0.4) ** 2).sum())
TABLE = Path(__file__).parent.parent / "docs" / "bad_inputs.md"


def _opt(tiny):
    return Optimizer(model=tiny)


def _raise(exc):
    def g(x):
        raise exc
    return g


def _nan_model(tiny):
    with torch.no_grad():
        tiny.head.weight.fill_(float("nan"))
    return Optimizer(model=tiny).minimize(f, X, budget=4, seed=0)


def _campaign_file(tmp, edit):
    camp = Campaign(X, optimizer=RandomSearch(), seed=0)
    camp.tell(0, 1.0)
    camp.save(tmp / "c.json")
    data = json.loads((tmp / "c.json").read_text())
    edit(data)
    (tmp / "c.json").write_text(json.dumps(data))
    return Campaign.load(tmp / "c.json", optimizer=RandomSearch())


def _old_default(tmp):
    from icee_bo.checkpoints import read_config

    camp = Campaign(X, seed=0)  # the shipped default (routed)
    camp.tell(0, 1.0)
    camp.save(tmp / "c.json")
    data = json.loads((tmp / "c.json").read_text())
    data["settings"]["optimizer"]["model_sha256"] = read_config("v3")["weights_sha256"]  # saved when v3 was the default
    (tmp / "c.json").write_text(json.dumps(data))
    return Campaign.load(tmp / "c.json")


def _other_encoding(tmp):
    from icee_bo.model import ICEEModel, ModelConfig

    model = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1, categorical=True)).eval()
    camp = Campaign(pd.DataFrame({"s": ["a", "b", "c"]}), optimizer=Optimizer(model=model))  # level codes
    camp.save(tmp / "c.json")
    return Campaign.load(tmp / "c.json", optimizer=RandomSearch())  # one-hot


def _warns_as_error(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn()


def _ckpt(tmp, tiny, edit):
    save_model(tmp, tiny)
    edit(tmp)
    return load_model(tmp)


def _cfg_edit(key, value):
    def edit(folder):
        c = json.loads((folder / "config.json").read_text())
        c["model"][key] = value
        (folder / "config.json").write_text(json.dumps(c))
    return edit


# id -> (callable(tiny_model, tmp_path), expected exception class or None for "works")
CASES = {
    "candidates-empty": (lambda m, t: _opt(m).minimize(f, np.zeros((0, 2)), budget=1), InputError),
    "candidates-not-2d": (lambda m, t: _opt(m).minimize(f, np.zeros(5), budget=1), InputError),
    "candidates-nonfinite": (lambda m, t: _opt(m).minimize(f, np.array([[0.0, np.nan], [1, 1]]), budget=1), InputError),
    "candidates-text": (lambda m, t: _opt(m).minimize(f, [["a", "b"]], budget=1), InputError),
    "candidates-too-wide": (lambda m, t: _opt(m).minimize(f, np.zeros((5, 9)), budget=1), InputError),
    "budget-out-of-range": (lambda m, t: _opt(m).minimize(f, X, budget=65), InputError),
    "budget-not-int": (lambda m, t: _opt(m).minimize(f, X, budget=2.5), InputError),
    "initial-out-of-range": (lambda m, t: _opt(m).minimize(f, X, budget=3, initial_indices=[64]), InputError),
    "initial-repeats": (lambda m, t: _opt(m).minimize(f, X, budget=3, initial_indices=[1, 1]), InputError),
    "initial-not-int": (lambda m, t: _opt(m).minimize(f, X, budget=3, initial_indices=[1.0]), InputError),
    "n-init-zero": (lambda m, t: _opt(m).minimize(f, X, budget=3, n_init=0), InputError),
    "target-nan": (lambda m, t: _opt(m).minimize(f, X, budget=3, target=float("nan")), InputError),
    "time-limit-nonpositive": (lambda m, t: _opt(m).minimize(f, X, budget=3, time_limit=0), InputError),
    "option-unknown": (lambda m, t: Optimizer(model=m, mode="best"), InputError),
    "acquisition-unavailable": (lambda m, t: Optimizer(model=m, acquisition="ei"), InputError),
    "chunk-nonpositive": (lambda m, t: Optimizer(model=m, chunk=-1), InputError),
    "shortlist-bad": (lambda m, t: Optimizer(model=m, shortlist=64), InputError),  # the tiny model has no first stage
    "categorical-unknown-column": (lambda m, t: _opt(m).minimize(f, X, budget=3, categorical=[7]), InputError),
    "categorical-and-log": (lambda m, t: Campaign(np.abs(X) + 1, optimizer=RandomSearch(), log=[0], categorical=[0]),
                            InputError),
    "f-raises": (lambda m, t: _opt(m).minimize(_raise(OSError("disk")), X, budget=3), EvaluationError),
    "f-nonfinite": (lambda m, t: _opt(m).minimize(lambda x: float("inf"), X, budget=3), EvaluationError),
    "f-not-a-number": (lambda m, t: _opt(m).minimize(lambda x: "high", X, budget=3), EvaluationError),
    "callback-raises": (lambda m, t: _opt(m).minimize(f, X, budget=3, callback=_raise(KeyError("k"))), CallbackError),
    "ctrl-c": (lambda m, t: _opt(m).minimize(_raise(KeyboardInterrupt()), X, budget=3), OptimizationInterrupted),
    "values-huge": (lambda m, t: _opt(m).minimize(lambda x: 1e300 * f(x), X, budget=5, seed=0), None),
    "values-outlier": (lambda m, t: _opt(m).minimize(lambda x: 1e300 if x[0] > 0.5 else f(x), X, budget=5, seed=0),
                       None),
    "values-constant": (lambda m, t: _opt(m).minimize(lambda x: 7.0, X, budget=5, seed=0), None),
    "model-nonfinite-scores": (lambda m, t: _nan_model(m), DecisionError),
    "tell-index-out-of-range": (lambda m, t: Campaign(X, optimizer=RandomSearch()).tell(64, 1.0), InputError),
    "tell-index-not-int": (lambda m, t: Campaign(X, optimizer=RandomSearch()).tell(1.5, 1.0), InputError),
    "tell-value-nonfinite": (lambda m, t: Campaign(X, optimizer=RandomSearch()).tell(1, float("nan")), InputError),
    "ask-too-many": (lambda m, t: Campaign(X, optimizer=RandomSearch()).ask(65), InputError),
    "ask-nonpositive": (lambda m, t: Campaign(X, optimizer=RandomSearch()).ask(0), InputError),
    "campaign-file-foreign": (lambda m, t: _campaign_file(t, lambda d: d.__setitem__("format", "x")), CampaignFileError),
    "campaign-file-bad-history": (lambda m, t: _campaign_file(t, lambda d: d["trials"][0].__setitem__("index", 99)),
                                  CampaignFileError),
    "campaign-file-other-candidates": (lambda m, t: _campaign_file(t, lambda d: d.__setitem__("fingerprint", "0")),
                                       CampaignFileError),
    "candidates-complex": (lambda m, t: _opt(m).minimize(f, X + 1j, budget=1), InputError),
    "candidates-huge-integers": (lambda m, t: Campaign(np.array([[2**53 + 1], [2**53 + 2]]), optimizer=RandomSearch()),
                                 InputError),
    "candidates-bfloat16": (lambda m, t: _opt(m).minimize(f, torch.tensor(X, dtype=torch.bfloat16), budget=3), None),
    "labels-not-unique": (lambda m, t: Campaign(pd.DataFrame({"a": [1.0, 2.0]}, index=[7, 7]), optimizer=RandomSearch()),
                          InputError),
    "label-as-position": (lambda m, t: _warns_as_error(lambda: Campaign(
        pd.DataFrame({"a": [1.0, 2.0, 3.0]}, index=[2, 0, 1]), optimizer=RandomSearch()).tell(2, 1.0)), UserWarning),
    "maximize-not-bool": (lambda m, t: Campaign(X, maximize="false", optimizer=RandomSearch()), InputError),
    "seed-negative": (lambda m, t: _opt(m).minimize(f, X, budget=3, seed=-1), InputError),
    "model-not-a-model": (lambda m, t: Optimizer(model=123), InputError),
    "device-unavailable": (lambda m, t: Optimizer(model=m, device="cuda:99"), InputError),
    "callback-not-callable": (lambda m, t: _opt(m).minimize(f, X, budget=3, callback=5), InputError),
    "time-limit-not-a-number": (lambda m, t: _opt(m).minimize(f, X, budget=3, time_limit="1"), InputError),
    "initial-scalar": (lambda m, t: _opt(m).minimize(f, X, budget=3, initial_indices=3), InputError),
    "enqueue-scalar": (lambda m, t: Campaign(X, optimizer=RandomSearch()).enqueue(5), InputError),
    "tell-value-overflow": (lambda m, t: Campaign(X, optimizer=RandomSearch()).tell(1, 10**400), InputError),
    "save-unrepresentable": (lambda m, t: Campaign(pd.DataFrame({"a": [1.0, 2.0]}, index=pd.date_range("2024", periods=2)),
                                                   optimizer=RandomSearch()).save(t / "c.json"), InputError),
    "campaign-file-edited-spec": (lambda m, t: _campaign_file(t, lambda d: d["candidates"]["columns"][0].__setitem__(
        "name", 5)), CampaignFileError),
    "campaign-file-repeated-queue": (lambda m, t: _campaign_file(t, lambda d: d.__setitem__("queue", [5, 5])),
                                     CampaignFileError),
    "campaign-file-float-version": (lambda m, t: _campaign_file(t, lambda d: d.__setitem__("version", 3.0)),
                                    CampaignFileError),
    "campaign-file-other-encoding": (lambda m, t: _other_encoding(t), CampaignFileError),
    "campaign-file-old-default": (lambda m, t: _old_default(t), CampaignFileError),
    "checkpoint-absurd-size": (lambda m, t: _ckpt(t, m, _cfg_edit("width", 2**20)), CheckpointError),
    "checkpoint-malformed-config": (lambda m, t: _ckpt(t, m, _cfg_edit("width", "wide")), CheckpointError),
    "checkpoint-tampered-weights": (lambda m, t: _ckpt(t, m, lambda p: (p / "model.safetensors").write_bytes(
        (p / "model.safetensors").read_bytes()[:-4] + b"\x00\x00\xc0\x7f")), CheckpointError),
    "checkpoint-edited-config": (lambda m, t: _ckpt(t, m, _cfg_edit("value_features", "rank")), CheckpointError),
    "checkpoint-missing": (lambda m, t: load_model(t / "nothing"), CheckpointError),
    "config-unknown-key": (lambda m, t: config_from_dict(TrainConfig, {"stepz": 3}), ConfigError),
    "config-out-of-range": (lambda m, t: config_from_dict(TrainConfig, {"lr": -1.0}), ConfigError),
    "train-minutes-nonpositive": (lambda m, t: training.train(TrainConfig(), t / "run", time_limit_s=0), InputError),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input(case, tiny_model, tmp_path):
    fn, exc = CASES[case]
    if exc is None:
        res = fn(tiny_model, tmp_path)
        assert len(set(res.indices.tolist())) == len(res.indices) and np.isfinite(res.y).all()
        return
    with pytest.raises(exc) as e:
        fn(tiny_model, tmp_path)
    assert str(e.value)  # every error says what is wrong
    if hasattr(e.value, "result") and case not in ("model-nonfinite-scores",):
        assert e.value.result is not None  # the evaluations made are kept


def test_the_table_lists_exactly_the_cases():
    ids = set(re.findall(r"^\| `([a-z0-9-]+)` \|", TABLE.read_text(), re.M))
    assert ids == set(CASES), (sorted(ids - set(CASES)), sorted(set(CASES) - ids))
