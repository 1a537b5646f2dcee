"""No silent wrong answers: numerics, signs, shared optimisers, partial results, checkpoints (issue 12)."""

import json
import time
import warnings

import numpy as np
import pytest
import torch

from icee_bo import Campaign, EvaluationError, Optimizer
from icee_bo.baselines import GPEI, ICEEAcquisition, RandomSearch
from icee_bo.checkpoints import load_model, save_model
from icee_bo.errors import CheckpointError, DecisionError, IceeBoError, InputError
from icee_bo.model import ICEEModel, ModelConfig
from icee_bo.optimizer import CallbackError, OptimizationInterrupted

X = np.random.default_rng(0).random((512, 2))
F = np.sin(5 * X[:, 0]) + np.cos(4 * X[:, 1]) + 0.3 * X[:, 0]


def f(x):
    return float(np.sin(5 * x[0]) + np.cos(4 * x[1]) + 0.3 * x[0])


@pytest.fixture(scope="module")
def shipped():
    return Optimizer()


# (1e-9, 1e8) is left out: 1e8 + 1e-9 f is not representable in float64 (its spacing at 1e8
# is 1.5e-8, so every value rounds to the same few numbers), whatever the optimiser does.
AFFINE = [(a, b) for a in (1e-9, 1.0, 1e9) for b in (0.0, 1e8) if not (a == 1e-9 and b == 1e8)]


@pytest.mark.parametrize("a,b", AFFINE)
def test_same_trajectory_under_affine_maps_of_y(shipped, a, b):
    base = shipped.minimize(f, X, budget=15, seed=0)
    res = shipped.minimize(lambda x: a * f(x) + b, X, budget=15, seed=0)
    assert res.indices.tolist() == base.indices.tolist()


def test_monotone_features_exist_and_a_constant_history_is_safe(shipped):
    res = shipped.minimize(lambda x: 3.0, X, budget=5, seed=0)  # all ties: no NaN, no crash
    assert len(set(res.indices.tolist())) == 5


@pytest.mark.parametrize("scale", [1e40, 1e200, 1e300])
def test_huge_values_are_not_a_scan_in_index_order(shipped, scale):
    res = shipped.minimize(lambda x: scale * f(x), X, budget=15, seed=0)
    base = shipped.minimize(f, X, budget=15, seed=0)
    assert res.indices.tolist() == base.indices.tolist()
    assert res.indices[1:6].tolist() != [0, 1, 2, 3, 4]


def test_failure_penalty_tell_keeps_the_optimiser_sane(shipped):
    camp = Campaign(X, seed=0, optimizer=shipped)
    for i in range(5):
        camp.tell(i, float(F[i]))
    camp.tell(5, 1e300)  # a typical failure penalty
    nxt = camp.ask(3)
    assert sorted(nxt) != [6, 7, 8] and not set(nxt) & set(range(6))


def test_candidates_spanning_the_float_range(shipped):
    Xb = (2 * X - 1) * 1e308  # rows within ±1e308: the span, 2e308, is not a float64
    assert np.isfinite(Xb).all()
    res = shipped.minimize(lambda x: f((x / 1e308 + 1) / 2), Xb, budget=12, seed=0)
    base = shipped.minimize(f, X, budget=12, seed=0)
    assert res.indices.tolist() == base.indices.tolist()


def test_nan_weights_raise_instead_of_choosing(tiny_model):
    with torch.no_grad():
        next(tiny_model.parameters()).fill_(float("nan"))
    opt = Optimizer(model=tiny_model)
    with pytest.raises(DecisionError, match="NaN or infinite") as e:
        opt.minimize(f, X, budget=5, seed=0)
    assert e.value.result is not None and len(e.value.result.y) == 1  # the first evaluation is kept


def test_gp_ei_with_huge_values_matches_unscaled():
    base = GPEI().minimize(f, X[:128], budget=8, seed=0, initial_indices=[0])
    res = GPEI().minimize(lambda x: 1e200 * f(x), X[:128], budget=8, seed=0, initial_indices=[0])
    assert res.indices.tolist() == base.indices.tolist()


def test_maximize_uses_the_users_sign_everywhere(shipped):
    seen = []
    res = shipped.maximize(lambda x: float(x[0]), X, budget=20, seed=0, target=0.99,
                           callback=lambda r: seen.append(r.y.copy()) and False)
    assert res.stopped in ("target", "budget")
    if res.stopped == "target":
        assert res.y[-1] >= 0.99
    assert np.all(res.y[:-1] < 0.99)  # it did not stop early on a value below the target
    assert np.allclose(seen[-1], res.y[:len(seen[-1])]) and np.all(res.y >= 0) and res.best_y == res.y.max()

    def bad(x):
        if bad.n == 3:
            raise RuntimeError("boom")
        bad.n += 1
        return float(x[0])
    bad.n = 0
    with pytest.raises(EvaluationError) as e:
        shipped.maximize(bad, X, budget=10, seed=0)
    assert np.all(e.value.result.y >= 0) and e.value.result.maximize  # values as f returned them


def test_one_optimizer_serves_interleaved_campaigns_on_different_sets(shipped):
    XA = np.random.default_rng(1).random((300, 2))
    XB = np.random.default_rng(2).random((700, 3))
    fa = lambda x: float(((x - 0.2) ** 2).sum())
    fb = lambda x: float(((x - 0.7) ** 2).sum())

    def run(camp, fn, Xs, k):
        i = camp.ask(1)[0]
        camp.tell(i, fn(Xs[i]))

    solo_a, solo_b = Campaign(XA, seed=0, optimizer=shipped), Campaign(XB, seed=1, optimizer=shipped)
    for k in range(12):
        run(solo_a, fa, XA, k)
    for k in range(12):
        run(solo_b, fb, XB, k)
    a, b = Campaign(XA, seed=0, optimizer=shipped), Campaign(XB, seed=1, optimizer=shipped)
    for k in range(12):
        run(a, fa, XA, k)
        ICEEAcquisition(shipped, XB, [0, 1], [0.5, 0.2])  # an acquisition in between changes nothing
        run(b, fb, XB, k)
    assert [h["index"] for h in a.history] == [h["index"] for h in solo_a.history]
    assert [h["index"] for h in b.history] == [h["index"] for h in solo_b.history]


def test_bad_chunk_is_refused(tiny_model):
    for chunk in (-1, 0, 2.5, True):
        with pytest.raises(InputError, match="chunk"):
            Optimizer(model=tiny_model, chunk=chunk)


def test_raising_callback_and_ctrl_c_keep_the_history(tiny_model):
    opt = Optimizer(model=tiny_model)

    def cb(r):
        if len(r.y) == 4:
            raise ZeroDivisionError("oops")
    with pytest.raises(CallbackError) as e:
        opt.minimize(f, X, budget=10, seed=0, callback=cb)
    assert len(e.value.result.y) == 4 and isinstance(e.value.__cause__, ZeroDivisionError)

    def interrupted(x):
        interrupted.n += 1
        if interrupted.n == 6:
            raise KeyboardInterrupt
        return f(x)
    interrupted.n = 0
    with pytest.raises(KeyboardInterrupt) as e:  # still a KeyboardInterrupt
        opt.minimize(interrupted, X, budget=10, seed=0)
    assert isinstance(e.value, OptimizationInterrupted) and len(e.value.result.y) == 5


def test_errors_share_one_root_and_keep_builtin_bases(tiny_model):
    with pytest.raises(IceeBoError):
        Optimizer(model=tiny_model).minimize(f, X, budget=0)
    with pytest.raises(ValueError):
        Optimizer(model=tiny_model).minimize(f, X, budget=0)
    with pytest.raises(IceeBoError):
        Campaign(X, optimizer=RandomSearch()).tell(10**6, 1.0)
    assert issubclass(EvaluationError, RuntimeError) and issubclass(EvaluationError, IceeBoError)


def test_fit_gp_warns_on_fitting_errors_only(monkeypatch):
    from botorch.exceptions.errors import ModelFittingError

    from icee_bo.baselines import gp

    def fail(mll, **kw):
        raise ModelFittingError("all attempts failed")
    monkeypatch.setattr(gp, "fit_gpytorch_mll", fail)
    with pytest.warns(RuntimeWarning, match="fit failed"):
        gp.fit_gp(torch.rand(4, 2, dtype=torch.float64), np.arange(4.0))

    def bug(mll, **kw):
        raise TypeError("a real bug")
    monkeypatch.setattr(gp, "fit_gpytorch_mll", bug)
    with pytest.raises(TypeError):
        gp.fit_gp(torch.rand(4, 2, dtype=torch.float64), np.arange(4.0))


# -- checkpoints ------------------------------------------------------------------------------

@pytest.fixture
def ckpt(tmp_path, tiny_model):
    save_model(tmp_path, tiny_model)
    return tmp_path


def _edit_config(folder, fn):
    cfg = json.loads((folder / "config.json").read_text())
    fn(cfg)
    (folder / "config.json").write_text(json.dumps(cfg))


@pytest.mark.parametrize("key,value", [("width", 2**20), ("history_layers", 10**5), ("d_max", 10**6),
                                       ("heads", 0), ("mlp_ratio", 1000)])
def test_absurd_sizes_are_refused_before_allocation(ckpt, key, value):
    _edit_config(ckpt, lambda c: c["model"].__setitem__(key, value))
    t0 = time.perf_counter()
    with pytest.raises(CheckpointError, match=key):
        load_model(ckpt)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("edit", [
    lambda c: c.pop("model"),
    lambda c: c.__setitem__("model", [1, 2]),
    lambda c: c["model"].__setitem__("width", "64"),
    lambda c: c["model"].__setitem__("width", 64.0),
    lambda c: c["model"].__setitem__("ei_head", "yes"),
    lambda c: c["model"].__setitem__("surprise", 1),
    lambda c: c["model"].__setitem__("score_rule", "magic"),
    lambda c: c.__setitem__("format_version", "2"),
    lambda c: c.pop("weights_sha256"),
    lambda c: c.__setitem__("weights_sha256", 5),
], ids=["no-model", "model-list", "width-str", "width-float", "bool-str", "unknown-key", "bad-rule", "version-str",
        "no-checksum", "checksum-int"])
def test_every_malformed_config_is_a_checkpoint_error(ckpt, edit):
    _edit_config(ckpt, edit)
    with pytest.raises(CheckpointError):
        load_model(ckpt)


def test_not_json_and_deep_json_are_checkpoint_errors(ckpt):
    (ckpt / "config.json").write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(CheckpointError):
        load_model(ckpt)
    (ckpt / "config.json").write_bytes(b"\xff\xfe")
    with pytest.raises(CheckpointError):
        load_model(ckpt)


def test_overwritten_weight_bytes_fail_the_checksum(ckpt):
    raw = bytearray((ckpt / "model.safetensors").read_bytes())
    raw[-8:] = b"\x00\x00\xc0\x7f" * 2  # NaN floats written over the last tensor's bytes
    (ckpt / "model.safetensors").write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="checksum"):
        load_model(ckpt)


def test_non_finite_weights_are_refused_even_with_a_matching_checksum(tmp_path, tiny_model):
    with torch.no_grad():
        tiny_model.head.bias.fill_(float("inf"))
    save_model(tmp_path, tiny_model)  # a consistent checksum over bad weights
    with pytest.raises(CheckpointError, match="non-finite"):
        load_model(tmp_path)


def test_exact_speed_settings_do_not_change_decisions(shipped):
    """Threads and chunking claim to be exact: the same indices on a fixed seed."""
    X2 = np.random.default_rng(5).random((3000, 2))
    base = Optimizer(threads=1).minimize(f, X2, budget=15, seed=0)
    for kw in ({"threads": 2}, {"chunk": 257}, {"threads": None}):
        assert Optimizer(**kw).minimize(f, X2, budget=15, seed=0).indices.tolist() == base.indices.tolist(), kw
