from icee_bo.benchmarks.scoreboard import SCOREBOARD


def _means_row(pc, capsys, runs, distinct):
    entry = next(e for e in SCOREBOARD if e.name == "sklearn-grids-cat4")  # budgets 10 / 25 / 50 / 100
    pc._means({label: {entry.name: r} for label, r in runs.items()}, [(label, None, None) for label in runs],
              [entry], distinct)
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith(f"| {entry.name} |"))
    return [c.strip() for c in row.split("|")[1:-1]]


def test_means_are_over_the_shared_runs_with_a_tables_relabelled_orders_counted_once(benchmark_script, capsys):
    pc = benchmark_script("paired_compare")
    flat = lambda v: (100, [v] * 100)  # N = 100 candidates, the same fraction better at every budget
    ref = {("t", 0): flat(0.1), ("t-order1", 0): flat(0.1), ("u", 0): flat(0.3), ("only-ref", 0): flat(0.9)}
    mine = {("t", 0): flat(0.2), ("t-order1", 0): flat(0.2), ("u", 0): flat(0.0)}
    cells = _means_row(pc, capsys, {"ref": ref, "mine": mine}, distinct=True)
    assert cells[1] == "2"  # t and t-order1 are one run for both; only-ref is not shared
    assert cells[2] == "20.00 / 20.00 / 20.00 / 20.00 (30.0 / 30.0 / 30.0 / 30.0)"
    assert cells[3] == "10.00 / 10.00 / 10.00 / 10.00 (20.0 / 20.0 / 20.0 / 20.0)"
    cells = _means_row(pc, capsys, {"ref": ref, "mine": mine}, distinct=False)
    assert cells[1] == "3" and cells[2].startswith("16.67 / ")
    mine[("t-order1", 0)] = flat(0.05)  # the orders now differ for one configuration: both count
    assert _means_row(pc, capsys, {"ref": ref, "mine": mine}, distinct=True)[1] == "3"


def test_a_configuration_spec_names_the_malformed_text():
    import pytest

    from icee_bo.benchmarks.scoreboard import parse_config
    from icee_bo.errors import InputError

    assert parse_config("a=b=c:d:pi") == ("a", "b=c:d", "pi")  # the label ends at the first "=", the model at the last ":"
    for bad in ("v19", "v19=models/v19", "=m:pi", "v19=:pi", "v19=m:"):
        with pytest.raises(InputError, match="LABEL=MODEL:ACQUISITION"):
            parse_config(bad)


def test_every_comparison_script_reads_configurations_with_the_one_parser(benchmark_script, capsys):
    import pytest

    for name in ("paired_compare", "per_task", "scoreboard_compare", "pool_size", "split_by_d"):
        with pytest.raises(SystemExit):
            benchmark_script(name).main(["not-a-spec", "--suite", "gp-d2"] if name == "per_task" else ["not-a-spec"])
        assert "invalid parse_config value: 'not-a-spec'" in capsys.readouterr().err
