"""Issue 17's red-team defects on the campaign and optimiser side: each test failed on ebb7607."""

import json
import os
import warnings

import numpy as np
import pandas as pd
import pytest
import torch

import icee_bo.optimizer as optimizer_module
from icee_bo import Campaign, Optimizer
from icee_bo.baselines import RandomSearch
from icee_bo.errors import CampaignFileError, InputError

X = np.random.default_rng(0).random((30, 2))
f = lambda x: float(((x - 0.4) ** 2).sum())


@pytest.fixture
def df():
    n = 12
    return pd.DataFrame({"depth": np.arange(n) % 4 + 1, "lr": np.linspace(0.1, 0.9, n),
                         "kind": ["a", "b", "c"] * (n // 3)}, index=range(100, 100 + n))


def _saved(tmp_path, camp, edit=None):
    camp.save(tmp_path / "c.json")
    if edit is not None:
        data = json.loads((tmp_path / "c.json").read_text())
        edit(data)
        (tmp_path / "c.json").write_text(json.dumps(data))
    return tmp_path / "c.json"


# -- 2. failed points are excluded, never pending ------------------------------------------
def test_failed_points_are_not_fantasised(tiny_model, monkeypatch):
    seen = []
    real = optimizer_module.fantasy_history

    def spy(index, y, pending):
        seen.append(np.asarray(pending).tolist())
        return real(index, y, pending)

    monkeypatch.setattr(optimizer_module, "fantasy_history", spy)
    camp = Campaign(X, seed=0, optimizer=Optimizer(model=tiny_model, batch="fantasy"))
    a = camp.ask(3)
    camp.mark_failed(a[0])
    camp.tell(a[1], 0.5)
    b = camp.ask(1)
    assert a[0] not in b and seen and seen[0] == [a[2]]  # a[2] is pending; the failed a[0] is not


def test_failed_points_are_not_passed_as_pending_to_any_proposer():
    calls = []

    class Spy(RandomSearch):
        def propose(self, state, history, q, rng):
            calls.append((np.nonzero(history.excluded)[0].tolist(), history.pending.tolist(), history.failed.tolist()))
            return super().propose(state, history, q, rng)

    camp = Campaign(X, seed=0, optimizer=Spy())
    a = camp.ask(2)
    camp.mark_failed(a[0])
    camp.tell(a[1], 1.0)
    camp.ask(1)
    excluded, pending, failed = calls[-1]
    assert a[0] in excluded and pending == [] and failed == [a[0]]


# -- 3. the campaign owns a copy -------------------------------------------------------------
def test_candidates_are_copied(df, tmp_path):
    frame = df.copy()
    camp = Campaign(frame, seed=0, optimizer=RandomSearch())
    a = camp.ask(1)
    expected = df.iloc[a[0]].to_dict()
    frame.loc[:, "lr"] = frame["lr"].to_numpy()[::-1]  # edits in place
    frame.loc[frame.index[0], "depth"] = 99
    frame["extra"] = 1.0  # a column added after construction
    camp.tell(a[0], 0.5)
    assert camp.best.x == expected
    b = camp.ask(1)
    assert b.rows.iloc[0].to_dict() == df.iloc[b[0]].to_dict()
    back = Campaign.load(_saved(tmp_path, camp), optimizer=RandomSearch())
    assert back.best.x == expected


def test_array_rows_are_private_and_read_only():
    arr = X.copy()
    camp = Campaign(arr, seed=0, optimizer=RandomSearch())
    camp.tell(3, 0.1)
    arr[3] = -1.0
    x = camp.best.x
    assert np.array_equal(x, X[3])
    with pytest.raises(ValueError):
        x[0] = 5.0


# -- 4. duplicate labels -------------------------------------------------------------------
def test_duplicate_labels_are_refused(df):
    with pytest.raises(InputError, match=r"unique.*\[100\]"):
        Campaign(df.set_axis([100, 100] + list(df.index[2:])), optimizer=RandomSearch())


# -- 5. integer labels given as positions ----------------------------------------------------
def test_integer_label_taken_as_position_warns(df):
    shuffled = df.reset_index(drop=True).sample(frac=1.0, random_state=0)
    camp = Campaign(shuffled, seed=0, optimizer=RandomSearch())
    label = int(shuffled.index[0])  # the label of position 0, also a valid position elsewhere
    assert label != 0
    with pytest.warns(UserWarning, match="by='label'"):
        camp.tell(label, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        camp.tell(label, 1.0, by="position")  # said explicitly: no warning
        camp.tell(label, 1.0, by="label")
        Campaign(df, seed=0, optimizer=RandomSearch()).tell(3, 1.0)  # 3 is no label: nothing ambiguous


# -- 7. export and plot ----------------------------------------------------------------------
def test_export_keeps_candidate_columns_named_like_its_own(tmp_path):
    cand = pd.DataFrame({"value": [1.0, 2.0, 3.0], "status": ["x", "y", "z"], "position": [7, 8, 9]})
    camp = Campaign(cand, seed=0, optimizer=RandomSearch())
    camp.tell(1, 0.25)
    out = camp.to_dataframe()
    assert out["value"].tolist() == [2.0] and out["status"].tolist() == ["y"] and out["position"].tolist() == [8]
    assert out["trial_value"].tolist() == [0.25] and out["trial_status"].tolist() == ["told"]
    assert out["trial_position"].tolist() == [1]
    with pytest.raises(InputError, match="trial_value"):
        Campaign(pd.DataFrame({"trial_value": [1.0, 2.0]}), optimizer=RandomSearch()).to_dataframe()


def test_plot_best_so_far_uses_replicate_means():
    import matplotlib

    matplotlib.use("Agg")
    camp = Campaign(X, seed=0, optimizer=RandomSearch())
    camp.tell(0, 1.0)
    camp.tell(1, 3.0)
    camp.tell(0, 9.0)  # candidate 0's mean is now 5: the best is candidate 1 (3)
    ax = camp.plot()
    best_line = [line for line in ax.get_lines() if line.get_label() == "best so far"][0]
    assert list(best_line.get_ydata()) == [1.0, 1.0, 3.0]
    assert camp.best.value == 3.0


# -- 8. edited campaign files ----------------------------------------------------------------
def _col(name):
    return lambda d: next(c for c in d["candidates"]["columns"] if c["name"] == name)


EDITS = {
    "queue-repeated": lambda d: d.__setitem__("queue", [5, 5]),
    "column-renamed": lambda d: _col("lr")(d).__setitem__("name", "LR"),
    "kind-changed": lambda d: _col("depth")(d).__setitem__("kind", "float"),
    "categorical-flag": lambda d: _col("lr")(d).__setitem__("categorical", True),
    "level-renamed": lambda d: _col("kind")(d).__setitem__("levels", ["A", "b", "c"]),
    "level-renamed-in-data": lambda d: [row.__setitem__(2, "A") for row in d["candidates"]["data"] if row[2] == "a"],
    "index-label": lambda d: d["candidates"]["index"].__setitem__(0, 999),
    "version-float": lambda d: d.__setitem__("version", float(d["version"])),
    "revision-float": lambda d: d.__setitem__("revision", 1.0),
    "trial-index-float": lambda d: d["trials"][0].__setitem__("index", float(d["trials"][0]["index"])),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_edited_campaign_files_are_refused(df, tmp_path, edit):
    camp = Campaign(df, seed=0, optimizer=RandomSearch())
    camp.tell(1, 0.5)
    camp.enqueue([5])
    Campaign.load(_saved(tmp_path, camp), optimizer=RandomSearch())  # unedited: loads
    with pytest.raises(CampaignFileError):
        Campaign.load(_saved(tmp_path, camp, EDITS[edit]), optimizer=RandomSearch())


def test_other_encoding_names_the_real_problem(df, tmp_path):
    from icee_bo.model import ICEEModel, ModelConfig

    model = ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1, categorical=True)).eval()
    camp = Campaign(df, seed=0, optimizer=Optimizer(model=model))  # codes for the string column
    camp.tell(0, 1.0)
    path = _saved(tmp_path, camp)
    with pytest.raises(CampaignFileError, match="encoded differently") as e:
        Campaign.load(path, optimizer=RandomSearch())
    assert "another candidate set" not in str(e.value)


def test_candidates_given_at_load_must_match_the_spec(df, tmp_path):
    camp = Campaign(df, seed=0, optimizer=RandomSearch())
    path = _saved(tmp_path, camp)
    assert Campaign.load(path, candidates=df.astype({"depth": "int32"}), optimizer=RandomSearch()).n == len(df)
    with pytest.raises(CampaignFileError, match="index"):
        Campaign.load(path, candidates=df.set_axis(range(len(df))), optimizer=RandomSearch())


# -- 9. types --------------------------------------------------------------------------------
def test_dtypes_come_back_as_they_went_in(tmp_path):
    cand = pd.DataFrame({"s": ["x", "y", "z", "x"], "i": pd.array([1, 2, 3, 4], dtype="Int64"),
                         "f": np.array([0.5, 0.25, 0.125, 1.0], dtype=np.float32),
                         "u": np.array([1, 2, 3, 2**40], dtype=np.uint64), "c": pd.Categorical(list("abca"))})
    camp = Campaign(cand, seed=0, optimizer=RandomSearch())
    camp.tell(2, 1.0)
    back = Campaign.load(_saved(tmp_path, camp), optimizer=RandomSearch())
    assert dict(back.candidates.dtypes) == dict(cand.dtypes)
    assert back.ask(1).rows["s"].dtype == cand["s"].dtype
    assert back.best.x == camp.best.x


@pytest.mark.parametrize("frame", [
    pd.DataFrame({"a": [1.0, 2.0]}, index=pd.MultiIndex.from_tuples([(0, "x"), (1, "y")])),
    pd.DataFrame({"a": [1.0, 2.0]}, index=[(0, 1), (1, 2)]),
    pd.DataFrame(np.eye(2), columns=pd.MultiIndex.from_tuples([("a", 1), ("a", 2)])),
    pd.DataFrame({"a": [1.0, 2.0]}, index=pd.date_range("2024-01-01", periods=2)),
], ids=["multiindex", "tuple-labels", "multiindex-columns", "datetime-index"])
def test_what_cannot_round_trip_is_refused_at_save(frame, tmp_path):
    camp = Campaign(frame, seed=0, optimizer=RandomSearch())
    camp.tell(0, 1.0)
    with pytest.raises(InputError, match="cannot be saved"):
        camp.save(tmp_path / "c.json")
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("cand", [
    pd.DataFrame({"u": np.array([2**63 + 1, 2**63 + 2, 3], dtype=np.uint64)}),
    pd.DataFrame({"i": [2**53 + 1, 2**53 + 2, 2**53 + 3, 2**53 + 4]}),
    np.array([[2**53 + 1], [2**53 + 2], [2**53 + 3], [2**53 + 4]]),
    np.array([[1 + 2j], [3 + 0j]]),
    torch.tensor([[1 + 2j], [3 + 0j]]),
], ids=["uint64-huge", "int-beyond-2^53-frame", "int-beyond-2^53-array", "complex-array", "complex-tensor"])
def test_unrepresentable_numbers_are_refused(cand):
    with pytest.raises(InputError, match="2\\^53|complex"):
        Campaign(cand, optimizer=RandomSearch())


def test_maximize_must_be_a_bool_and_means_do_not_overflow():
    with pytest.raises(InputError, match="maximize"):
        Campaign(X, maximize="false", optimizer=RandomSearch())
    camp = Campaign(X, seed=0, optimizer=RandomSearch())
    camp.tell(0, -1e308)
    camp.tell(0, -1e308)
    assert camp.best.value == -1e308


def test_bfloat16_candidates_are_used_exactly(tiny_model):
    t = torch.tensor(X, dtype=torch.bfloat16)
    res = Optimizer(model=tiny_model).minimize(f, t, budget=3, seed=0)
    assert np.array_equal(res.x, t.double().numpy()[res.indices])


# -- 10. errors at the boundary, naming the problem ------------------------------------------
RAW = {
    "model-int": (lambda m: Optimizer(model=123), "model"),
    "device-unavailable": (lambda m: Optimizer(model=m, device="cuda:99" if torch.cuda.is_available() else "cuda"),
                           "device"),
    "device-nonsense": (lambda m: Optimizer(model=m, device="gpu please"), "device"),
    "enqueue-scalar": (lambda m: Campaign(X, optimizer=RandomSearch()).enqueue(5), "list"),
    "seed-negative": (lambda m: Campaign(X, seed=-1, optimizer=RandomSearch()), "seed"),
    "minimize-seed-negative": (lambda m: RandomSearch().minimize(f, X, budget=2, seed=-1), "seed"),
    "initial-scalar": (lambda m: RandomSearch().minimize(f, X, budget=2, initial_indices=3), "initial_indices"),
    "time-limit-string": (lambda m: RandomSearch().minimize(f, X, budget=2, time_limit="1"), "time_limit"),
    "tell-huge-int": (lambda m: Campaign(X, optimizer=RandomSearch()).tell(0, 10**400), "value"),
    "f-not-callable": (lambda m: RandomSearch().minimize(5, X, budget=2), "callable"),
}


@pytest.mark.parametrize("case", sorted(RAW))
def test_bad_arguments_raise_input_errors(case, tiny_model):
    fn, word = RAW[case]
    with pytest.raises(InputError, match=word):
        fn(tiny_model)


def test_callback_is_refused_before_any_evaluation():
    calls = []
    with pytest.raises(InputError, match="callback"):
        RandomSearch().minimize(lambda x: calls.append(x) or 0.0, X, budget=3, callback=5)
    assert calls == []


def test_enqueue_names_why_a_position_is_taken():
    camp = Campaign(X, seed=0, optimizer=RandomSearch())
    a = camp.ask(1)
    with pytest.raises(InputError, match="already pending"):
        camp.enqueue([a[0]])


# -- 11. files -------------------------------------------------------------------------------
def test_save_keeps_the_file_mode_and_clears_stale_temporaries(tmp_path):
    camp = Campaign(X, seed=0, optimizer=RandomSearch())
    path = tmp_path / "c.json"
    old = os.umask(0o022)
    try:
        camp.save(path)
    finally:
        os.umask(old)
    assert (path.stat().st_mode & 0o777) == 0o644  # a new file: the umask's mode, not 0600
    os.chmod(path, 0o640)
    stale = tmp_path / "c.json.k1ll3d.tmp"
    stale.write_text("x" * 1000)  # what a kill -9 mid-save leaves
    camp.tell(0, 1.0)
    camp.save(path)
    assert (path.stat().st_mode & 0o777) == 0o640
    assert not stale.exists() and sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".tmp") == []
