"""The TPE baseline's protocol and the scoreboard's arithmetic."""

import json

import numpy as np
import pytest

pytest.importorskip("optuna")

from icee_bo.baselines.tpe import GRID_LEVELS, TPE  # noqa: E402
from icee_bo.benchmarks import scoreboard as sb  # noqa: E402
from icee_bo.benchmarks.runner import model_identity  # noqa: E402


def test_tpe_is_reproducible_distinct_and_beats_random_on_a_bowl():
    X = np.random.default_rng(0).random((512, 3))
    f = lambda x: float(((x - 0.3) ** 2).sum())
    a = TPE().minimize(f, X, budget=40, seed=1)
    b = TPE().minimize(f, X, budget=40, seed=1)
    assert a.indices.tolist() == b.indices.tolist()
    assert len(set(a.indices.tolist())) == 40
    from icee_bo.baselines import RandomSearch

    rnd = [RandomSearch().minimize(f, X, budget=40, seed=s).y.min() for s in range(5)]
    assert a.y.min() < np.median(rnd)


def test_tpe_space_grids_categories_and_snapping():
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.random(200), rng.integers(0, 4, 200) / 3.0, rng.integers(0, 3, 200).astype(float)])
    s = TPE().prepare(X, cat=np.array([False, False, True]))
    d = TPE()._distributions(s)
    assert type(d["x0"]).__name__ == "FloatDistribution"
    assert type(d["x1"]).__name__ == "IntDistribution" and (d["x1"].low, d["x1"].high) == (0, 3)
    assert type(d["x2"]).__name__ == "CategoricalDistribution" and len(d["x2"].choices) == 3
    # a snapped point is the nearest free candidate, with one unit per categorical mismatch
    i = 17
    params = TPE()._params(s, i)
    free = np.arange(200)
    assert TPE()._snap(s, params, free) == int(np.flatnonzero((X == X[i]).all(1))[0])
    free = np.setdiff1d(free, np.flatnonzero((X == X[i]).all(1)))
    j = TPE()._snap(s, params, free)
    assert j in free and X[j, 2] == X[i, 2] and X[j, 1] == X[i, 1]  # a mismatch costs more than any float gap
    assert GRID_LEVELS >= 4


def test_tpe_batch_and_pending_are_distinct_and_free():
    X = np.random.default_rng(2).random((64, 2))
    s = TPE().prepare(X)
    from icee_bo.core.proposer import History

    history = History.of([0, 1, 2], [1.0, 0.5, 2.0], 64, pending=[3, 4], failed=[5])  # 0..2 told, 3, 4 pending
    picks = TPE().propose(s, history, 6, np.random.default_rng(0))
    assert len(set(picks.tolist())) == 6 and not history.excluded[picks].any()


def test_floored_ratio():
    assert sb.floored_ratio(0.0, 0.0, 100) == 1.0
    assert sb.floored_ratio(0.02, 0.01, 100) == pytest.approx(2.0)
    assert sb.floored_ratio(0.0, 0.05, 100) == pytest.approx(0.005 / 0.05)


def _rec(method, task, seed, frac, model=None):
    r = {"method": method, "task": task, "seed": seed, "status": "ok", "n": 100, "spec": {"t": task},
         "scale_free": frac}
    if model:
        r["model"] = model
    return r


def test_table_pairs_runs_and_reports_geomean_and_worst(tmp_path, monkeypatch):
    entry = sb.ScoreSuite("toy", "synthetic", {}, 50, (0, 1), (0,))
    monkeypatch.setattr(sb, "SCOREBOARD", (entry,))
    mid = model_identity("models/v2")
    recs = []
    for seed in (0, 1):
        for task in ("a", "b"):
            recs += [_rec("icee-greedy-pi", task, seed, [0.2] * 50, mid), _rec("gp-ei", task, seed, [0.1] * 50),
                     _rec("tpe", task, seed, [0.4] * 50), _rec("random", task, seed, [0.8] * 50)]
    recs.append(_rec("icee-greedy-pi", "a", 0, [0.9] * 50, "another-model"))  # another model's run is ignored
    recs.append(_rec("gp-ei", "c", 0, [0.0] * 50))  # unpaired: no ICEE run on task c
    (tmp_path / "toy").mkdir()
    (tmp_path / "toy" / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    table, summary = sb.scoreboard_table(tmp_path, "models/v2", "pi", quick=False)
    assert "| toy | 4 |" in table
    assert summary["gp-ei"]["geomean"] == pytest.approx(2.0) and summary["gp-ei"]["above_1"] == 3
    assert summary["tpe"]["geomean"] == pytest.approx(0.5) and summary["random"]["geomean"] == pytest.approx(0.25)
    _, quick = sb.scoreboard_table(tmp_path, "models/v2", "pi", quick=True)
    assert quick["gp-ei"]["geomean"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="Unknown scoreboard suite"):
        sb.scoreboard_table(tmp_path, "models/v2", "pi", suites=["nope"])


def test_model_coverage_by_dimension():
    d16 = next(e for e in sb.SCOREBOARD if e.name == "gp-d16")
    d8 = next(e for e in sb.SCOREBOARD if e.name == "gp-d8")
    assert not sb._model_covers("models/v2", d16) and sb._model_covers("models/v2", d8)
    assert sb._model_covers(None, d16)


def test_suite_records_reads_the_seeds_asked_for(tmp_path):
    entry = next(e for e in sb.SCOREBOARD if e.name == "hpobench-noisy")
    (tmp_path / entry.name).mkdir()
    lines = [json.dumps({"task": "t", "seed": s, "spec": {}, "method": "random", "status": "ok"}) for s in (0, 1, 2, 3, 4)]
    (tmp_path / entry.name / "runs.jsonl").write_text("\n".join(lines) + "\n")
    assert sorted(r["seed"] for r in sb.suite_records(tmp_path, entry, quick=False)) == sorted(entry.seeds)
    assert sorted(r["seed"] for r in sb.suite_records(tmp_path, entry, quick=False, seeds=[3, 4])) == [3, 4]
