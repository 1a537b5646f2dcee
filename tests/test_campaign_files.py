"""Campaigns for real experiments: dtypes, labels, log scales, failed trials, export, safe saves (issue 13)."""

import json
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from icee_bo import Campaign, Optimizer
from icee_bo.baselines import GPEI, RandomSearch
from icee_bo.errors import CampaignFileError, InputError


@pytest.fixture
def df():
    n = 24
    return pd.DataFrame({
        "max_depth": np.arange(n) % 6 + 2,
        "lr": np.tile([1e-4, 1e-3, 1e-2, 1e-1], n // 4),
        "criterion": pd.Categorical(["gini", "entropy", "log_loss"] * (n // 3), categories=["log_loss", "gini", "entropy"]),
        "bootstrap": [True, False] * (n // 2),
        7: np.linspace(0.1, 0.9, n),  # a non-string column name
    }, index=range(1000, 1000 + n))


def test_rows_come_back_as_they_went_in(df, tmp_path, tiny_model):
    camp = Campaign(df, seed=0, optimizer=Optimizer(model=tiny_model))
    a = camp.ask(2)
    camp.tell(a[0], 0.5)
    x = camp.best.x
    assert type(x["max_depth"]) is int and type(x["bootstrap"]) is bool and type(x["lr"]) is float
    assert x["criterion"] in ("gini", "entropy", "log_loss") and 7 in x
    camp.save(tmp_path / "c.json")
    back = Campaign.load(tmp_path / "c.json", optimizer=Optimizer(model=tiny_model))
    assert back.best.x == x
    assert list(back.candidates.index) == list(df.index) and list(back.candidates.columns) == list(df.columns)
    assert list(back.candidates["criterion"].cat.categories) == ["log_loss", "gini", "entropy"]
    assert back.candidates["max_depth"].dtype.kind == "i"


def test_labels_or_positions_explicitly(df, tiny_model):
    camp = Campaign(df, seed=0, optimizer=Optimizer(model=tiny_model))
    with pytest.raises(InputError, match="by='label'"):
        camp.tell(1030, 1.0)
    camp.tell(1003, 1.0, by="label")
    assert camp.history[0]["index"] == 3
    a = camp.ask(2)
    assert a.labels == [df.index[i] for i in a]
    with pytest.raises(InputError, match="not in the candidates' index"):
        camp.tell(5, 1.0, by="label")


def test_log_columns_explicit_auto_and_saved(df, tmp_path, tiny_model):
    auto = Campaign(df, seed=0, optimizer=Optimizer(model=tiny_model))
    assert auto.log_columns == ["lr"]
    lr_col = list(df.columns).index("lr")
    assert np.allclose(np.diff(np.unique(auto.X[:, lr_col])), 1.0)  # log10 grid: evenly spaced
    none = Campaign(df, seed=0, optimizer=Optimizer(model=tiny_model), log=None)
    assert none.log_columns == []
    with pytest.raises(InputError, match="values <= 0"):
        Campaign(df.assign(lr=df["lr"] - 1e-4), optimizer=RandomSearch(), log=["lr"])
    auto.save(tmp_path / "c.json")
    assert Campaign.load(tmp_path / "c.json", optimizer=RandomSearch()).log_columns == ["lr"]


def test_failed_and_released_trials(tiny_model):
    X = np.random.default_rng(0).random((6, 2))
    camp = Campaign(X, seed=0, optimizer=RandomSearch())
    a = camp.ask(3)
    camp.mark_failed(a[0])
    camp.release(a[1])
    camp.tell(a[2], 1.0)
    assert camp.failed == [a[0]] and camp.pending == [] and camp.best.index == a[2]
    rest = camp.ask(4)  # everything but the failed and the told one
    assert a[0] not in rest and a[1] in rest
    with pytest.raises(InputError, match="not pending"):
        camp.mark_failed(a[2])
    with pytest.raises(InputError, match="marked failed"):
        camp.tell(a[0], 3.0)


def test_export_repr_and_plot(df, tmp_path, tiny_model):
    camp = Campaign(df, seed=0, optimizer=Optimizer(model=tiny_model))
    a = camp.ask(3)
    camp.tell(a[0], 0.3)
    camp.tell(a[0], 0.5)
    camp.mark_failed(a[1])
    out = camp.to_dataframe()
    assert list(out["trial_status"]) == ["pending", "told", "told", "failed"]
    assert list(out["trial_replicates"])[1:3] == [1, 2] and "max_depth" in out and "trial_label" in out
    assert out["trial_told_at"].notna().sum() == 3
    camp.to_csv(tmp_path / "c.csv")
    assert len(pd.read_csv(tmp_path / "c.csv")) == 4
    assert "told=1" in repr(camp) and "pending=1" in repr(camp) and "best=0.4" in repr(camp)
    import matplotlib

    matplotlib.use("Agg")
    ax = camp.plot()
    assert len(ax.lines) == 1 and ax.collections[0].get_offsets().shape[0] == 2


def test_settings_survive_save_and_load(tmp_path):
    X = np.random.default_rng(0).random((50, 2))
    camp = Campaign(X, seed=np.int64(3), optimizer=Optimizer(mode="sample", batch="fantasy", acquisition="pi"))
    camp.tell(0, 1.0)
    camp.save(tmp_path / "c.json")
    back = Campaign.load(tmp_path / "c.json")
    assert (back.optimizer.mode, back.optimizer.batch, back.optimizer.acquisition) == ("sample", "fantasy", "pi")
    assert back.seed == 3
    data = json.loads((tmp_path / "c.json").read_text())
    data["settings"]["optimizer"]["model_sha256"] = "0" * 64
    (tmp_path / "d.json").write_text(json.dumps(data))
    with pytest.raises(CampaignFileError, match="model_sha256"):
        Campaign.load(tmp_path / "d.json")
    gp = Campaign(X, seed=0, optimizer=GPEI())
    gp.save(tmp_path / "g.json")
    assert type(Campaign.load(tmp_path / "g.json").optimizer).__name__ == "GPEI"


def test_two_objects_cannot_drop_each_others_tells(tmp_path):
    X = np.random.default_rng(0).random((20, 2))
    p = tmp_path / "c.json"
    Campaign(X, seed=0, optimizer=RandomSearch()).save(p)
    a = Campaign.load(p, optimizer=RandomSearch())
    b = Campaign.load(p, optimizer=RandomSearch())
    a.tell(1, 1.0)
    a.save(p)
    b.tell(2, 2.0)
    with pytest.raises(CampaignFileError, match="revision 2"):
        b.save(p)
    with pytest.raises(CampaignFileError, match="never loaded"):
        Campaign(X, optimizer=RandomSearch()).save(p)
    assert [h["index"] for h in Campaign.load(p, optimizer=RandomSearch()).history] == [1]


def _writer(path, k, rounds):
    X = np.random.default_rng(0).random((400, 2))
    for r in range(rounds):
        while True:
            try:
                camp = Campaign.load(path, optimizer=RandomSearch())
                camp.tell(k * rounds + r, float(k))
                camp.save(path)
                break
            except CampaignFileError as e:
                if "revision" not in str(e):
                    raise


def _reader(path, n, out):
    bad = 0
    for _ in range(n):
        try:
            json.loads(Path(path).read_text())
        except json.JSONDecodeError:
            bad += 1
    out.put(bad)


def test_concurrent_processes_never_corrupt_or_lose_tells(tmp_path):
    p = str(tmp_path / "c.json")
    Campaign(np.random.default_rng(0).random((400, 2)), seed=0, optimizer=RandomSearch()).save(p)
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(p, k, 6)) for k in range(3)] + [ctx.Process(target=_reader, args=(p, 300, q))]
    for pr in procs:
        pr.start()
    for pr in procs:
        pr.join(120)
        assert pr.exitcode == 0
    assert q.get() == 0  # no reader ever saw a torn file
    told = sorted(h["index"] for h in Campaign.load(p, optimizer=RandomSearch()).history)
    assert told == list(range(18))  # every tell of every process is there


@pytest.mark.parametrize("edit,field", [
    (lambda d: d.__setitem__("maximize", "false"), "maximize"),
    (lambda d: d["trials"][0].__setitem__("index", 1.5), "trials[0].index"),
    (lambda d: d["trials"][0].__setitem__("index", "1"), "trials[0].index"),
    (lambda d: d["trials"].append(dict(d["trials"][0], status="pending", value=None)), "trials[2]"),
    (lambda d: d.__setitem__("n", 11), "'n'"),
    (lambda d: d.__setitem__("version", True), "version"),
    (lambda d: d["trials"][1].__setitem__("value", None), "trials[1]"),
])
def test_tampered_files_name_the_file_and_the_field(tmp_path, edit, field):
    camp = Campaign(np.random.default_rng(0).random((10, 2)), seed=0, optimizer=RandomSearch())
    a = camp.ask(2)
    camp.tell(a[0], 1.0)
    camp.tell(a[1], 2.0)
    camp.save(tmp_path / "c.json")
    d = json.loads((tmp_path / "c.json").read_text())
    edit(d)
    (tmp_path / "t.json").write_text(json.dumps(d))
    with pytest.raises(CampaignFileError) as e:
        Campaign.load(tmp_path / "t.json", optimizer=RandomSearch())
    assert "t.json" in str(e.value) and field in str(e.value)


def test_deeply_nested_json_is_refused(tmp_path):
    (tmp_path / "deep.json").write_text('{"format": "icee-bo-campaign", "x": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(CampaignFileError, match="deep.json"):
        Campaign.load(tmp_path / "deep.json", optimizer=RandomSearch())


def test_save_errors_name_the_real_path(tmp_path):
    camp = Campaign(np.random.default_rng(0).random((10, 2)), seed=0, optimizer=RandomSearch())
    (tmp_path / "adir").mkdir()
    with pytest.raises((InputError, CampaignFileError)) as e:
        camp.save(tmp_path / "adir")  # a directory, not a file
    assert str(tmp_path / "adir") in str(e.value) and ".tmp" not in str(e.value)


def test_the_fast_schema_check_accepts_nothing_the_strict_one_refuses(tmp_path):
    # issue 17: a 200k-trial file took 13-17 s to load, 95% of it jsonschema; the compiled validator
    # decides now, so it must never accept a file the strict (int-is-int) validator refuses
    import copy
    import random

    import fastjsonschema

    from icee_bo.core.campaign_file import _fast_validator, _validator

    camp = Campaign(pd.DataFrame({"a": np.arange(6.0), "s": list("abcabc")}), seed=0, optimizer=RandomSearch())
    b = camp.ask(3)
    camp.tell(b[0], 1.0)
    camp.mark_failed(b[1])
    camp.save(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    paths = []

    def walk(o, at):
        paths.append(at)
        for k, v in (o.items() if isinstance(o, dict) else enumerate(o) if isinstance(o, list) else ()):
            walk(v, at + [k])

    walk(data, [])
    rng = random.Random(0)
    for _ in range(400):
        d = copy.deepcopy(data)
        at = rng.choice(paths[1:])
        parent = d
        for k in at[:-1]:
            parent = parent[k]
        parent[at[-1]] = rng.choice([1.0, 2, True, None, "x", [], {}, -1, 1.5, [1, 1]])
        try:
            _fast_validator(3)(d)
        except fastjsonschema.JsonSchemaException:
            continue
        assert _validator(3).is_valid(d), at
