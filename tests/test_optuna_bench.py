def _rec(sampler, regret, model=None):
    r = {"problem": "Branin", "sampler": sampler, "seed": 0, "budget": 10, "regret": [regret] * 10,
         "sampler_s": [0.001] * 10, "wall_s": 0.1}
    return r if model is None else {**r, "model": model}


def test_an_earlier_defaults_studies_never_enter_the_table(benchmark_script):
    bench = benchmark_script("optuna_bench")
    recs = [_rec("tpe", 1.0), _rec("gp", 1.0), _rec("random", 1.0), _rec("icee", 100.0, model="old"),
            _rec("icee", 0.5, model="new")]
    kept = bench.current(recs, "new")
    assert [r.get("model") for r in kept if r["sampler"] == "icee"] == ["new"]
    row = next(line for line in bench.table(kept).splitlines() if line.startswith("| synthetic (1) | 10 |"))
    assert row.split("|")[-4].strip() == "0.50"  # icee / tpe from the new default's study alone
    assert bench._key(recs[3]) != bench._key(recs[4])  # so the new default's studies are run, not skipped
