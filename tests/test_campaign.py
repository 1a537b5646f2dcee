import json
import uuid

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from icee_bo import Campaign, Optimizer


@pytest.fixture
def opt(tiny_model):
    return Optimizer(model=tiny_model)


@pytest.fixture
def X():
    return np.random.default_rng(0).random((40, 3))


def test_ask_tell_pending_and_best(opt, X):
    camp = Campaign(X, seed=0, optimizer=opt)
    first = camp.ask(3)
    assert len(set(first)) == 3 and camp.pending == list(first)
    assert np.allclose(first.rows, X[list(first)])
    camp.tell(first[2], 1.0)  # any order
    second = camp.ask(4)
    assert not set(second) & set(first)  # pending never re-proposed
    camp.tell(first[0], 0.5)
    camp.tell(first[0], 1.5)  # replicate: mean 1.0
    camp.tell(first[1], 0.9)
    assert camp.best.index == first[1] and camp.best.value == 0.9
    assert [h["index"] for h in camp.history] == [first[2], first[0], first[0], first[1]]


def test_maximize_is_converted_once(opt, X):
    camp = Campaign(X, maximize=True, seed=0, optimizer=opt)
    a = camp.ask(2)
    camp.tell(a[0], 3.0)
    camp.tell(a[1], 7.0)
    assert camp.best.value == 7.0 and camp.best.index == a[1]


@pytest.mark.parametrize("batch", ["fantasy", "sample"])
def test_batches_are_distinct_and_fresh(tiny_model, X, batch):
    camp = Campaign(X, seed=1, optimizer=Optimizer(model=tiny_model, batch=batch, mode="sample"))
    b0 = camp.ask(1)
    camp.tell(b0[0], 0.0)
    b = camp.ask(8)
    assert len(set(b)) == 8 and b0[0] not in b


def test_bad_tells_and_asks_do_not_corrupt(opt, X):
    camp = Campaign(X, seed=0, optimizer=opt)
    a = camp.ask(2)
    camp.tell(a[0], 1.0)
    state = json.dumps(camp.to_dict())
    with pytest.raises(ValueError, match="not in the candidate set"):
        camp.tell(40, 1.0)
    with pytest.raises(ValueError, match="not in the candidate set"):
        camp.tell(-1, 1.0)
    with pytest.raises(ValueError, match="finite"):
        camp.tell(a[1], float("nan"))
    with pytest.raises(ValueError, match="finite"):
        camp.tell(a[1], float("inf"))
    with pytest.raises(ValueError, match="only 38 candidates"):
        camp.ask(39)
    assert json.dumps(camp.to_dict()) == state


def test_save_load_round_trip_and_refusals(opt, X, tmp_path):
    camp = Campaign(X, seed=0, optimizer=opt)
    a = camp.ask(3)
    camp.tell(a[0], 2.0)
    p = tmp_path / "c.json"
    camp.save(p)
    back = Campaign.load(p, optimizer=opt)
    assert [(h["index"], h["value"]) for h in back.history] == [(a[0], 2.0)]
    assert back.pending == camp.pending
    assert back.ask(2) == camp.ask(2)  # same rng state, same proposals
    with pytest.raises(ValueError, match="another candidate set"):
        Campaign.load(p, candidates=X[::-1].copy(), optimizer=opt)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a readable campaign file"):
        Campaign.load(tmp_path / "bad.json", optimizer=opt)
    (tmp_path / "foreign.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="not an icee-bo campaign"):
        Campaign.load(tmp_path / "foreign.json", optimizer=opt)
    d = json.loads(p.read_text())
    del d["trials"]
    (tmp_path / "trunc.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="trials"):
        Campaign.load(tmp_path / "trunc.json", optimizer=opt)


def test_interrupted_save_keeps_last_good_file(opt, X, tmp_path, monkeypatch):
    camp = Campaign(X, seed=0, optimizer=opt)
    camp.tell(0, 1.0)
    p = tmp_path / "c.json"
    camp.save(p)
    camp.tell(1, 0.5)
    import icee_bo.core.campaign_file as cm

    def boom(*a, **k):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(cm.json, "dump", boom)
    with pytest.raises(KeyboardInterrupt):
        camp.save(p)
    monkeypatch.undo()
    back = Campaign.load(p, optimizer=opt)
    assert [h["index"] for h in back.history] == [0]


def test_dataframe_candidates(opt, tmp_path):
    df = pd.DataFrame({"lr": [0.1, 0.01, 0.001, 0.05] * 5, "layers": [1, 2, 3, 4, 5] * 4,
                       "act": ["relu", "tanh"] * 10, "bn": [True, False, False, True] * 5})
    camp = Campaign(df, seed=0, optimizer=opt)
    assert camp.X.shape == (20, 5)  # lr, layers, 2 one-hot, bn
    a = camp.ask(2)
    assert list(a.rows.columns) == ["lr", "layers", "act", "bn"]
    camp.tell(a[0], 0.3)
    assert camp.best.x == df.iloc[a[0]].to_dict()
    camp.save(tmp_path / "df.json")
    back = Campaign.load(tmp_path / "df.json", optimizer=opt)
    assert back.best.x == camp.best.x
    bad = pd.DataFrame({"when": pd.date_range("2020-01-01", periods=4)})
    with pytest.raises(ValueError, match="unsupported dtype"):
        Campaign(bad, optimizer=opt)
    mixed = pd.DataFrame({"m": ["a", 1, "b", 2.0]})
    with pytest.raises(ValueError, match="mixes strings"):
        Campaign(mixed, optimizer=opt)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(st.tuples(st.sampled_from(["ask", "tell", "save"]), st.integers(1, 3), st.floats(-5, 5)),
                    min_size=1, max_size=25),
       maximize=st.booleans())
def test_random_interleavings_keep_invariants(tiny_model, tmp_path, ops, maximize):
    X = np.random.default_rng(2).random((30, 2))
    opt = Optimizer(model=tiny_model)
    path = tmp_path / f"h-{uuid.uuid4().hex}.json"  # tmp_path is shared by hypothesis examples
    camp = Campaign(X, seed=0, optimizer=opt, maximize=maximize)
    tells = []
    for op, k, v in ops:
        if op == "ask":
            free = 30 - len(set(i for i, _ in tells) | set(camp.pending))
            if k > free:
                with pytest.raises(ValueError):
                    camp.ask(k)
                continue
            told = set(i for i, _ in tells)
            before = set(camp.pending)
            got = camp.ask(k)
            assert len(set(got)) == k and not (set(got) & (told | before))
        elif op == "tell" and camp.pending:
            i = camp.pending[k % len(camp.pending)]
            camp.tell(i, v)
            tells.append((i, v))
        elif op == "save":
            camp.save(path)
            camp = Campaign.load(path, optimizer=opt)
    assert [(h["index"], h["value"]) for h in camp.history] == tells
    if tells:
        means = {}
        for i, v in tells:
            means.setdefault(i, []).append(v)
        vals = {i: float(np.mean(v)) for i, v in means.items()}
        target = max(vals.values()) if maximize else min(vals.values())
        assert camp.best.value == pytest.approx(target)
