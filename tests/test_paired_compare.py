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
