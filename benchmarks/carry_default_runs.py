"""Carry the shipped default's committed runs across a new (or re-modelled) route that cannot change them.

    python benchmarks/carry_default_runs.py --old-identity HASH --added MODEL [--root R ...] [--check K]

A route inserted into ``icee_bo.routing.ROUTES`` (or an existing route given another model) takes the candidate
sets it serves that no earlier route serves; every other set is decided by the same route, model, acquisition and code as before, so its runs
are the same runs. For every scoreboard suite under each ``--root``, this re-keys the runs of the previous
default (``--old-identity``, the ``model`` field of its records) to the current default's identity, on the
tasks whose sets the current default does not send to ``--added`` (the route each task takes is read from
``Optimizer().route`` on that task's own encoded candidates, as a run would compute it). The tasks it does
send there are new decisions: with ``--added-runs METHOD:IDENTITY`` (e.g. ``icee-greedy-pi:<weights sha256>``, the
runs of the added route's checkpoint and acquisition on its own, which decide those sets as the route does) they
are carried from those runs; else they are listed, to be run (``benchmarks/scoreboard.py``). ``--check K``
first re-runs K of the runs to be carried of each kind, smallest tables first, and stops unless each one's proposals are
identical to the committed run's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from icee_bo import Optimizer
from icee_bo.benchmarks.runner import initial_indices, read_records, run_key, run_one
from icee_bo.benchmarks.scoreboard import SCOREBOARD
from icee_bo.benchmarks.suites import make_task
from icee_bo.routing import ROUTES, default_identity

METHOD = "icee-greedy"  # the shipped default's runner name


def route_of(opt: Optimizer, spec: dict) -> str:
    """The model of the route that ``opt`` (the shipped default) takes for ``spec``'s task, found by one
    decision along the runner's own path (same encoding of the candidates and categorical flags)."""
    task = make_task(spec)
    taken: list[int] = []
    route = opt.route
    opt.route = lambda X, cat=None: taken.append(route(X, cat)) or taken[-1]
    try:
        init = initial_indices(task.design_key or task.name, len(task.X), 0, 1)
        opt.minimize(lambda i: float(task.values[i]), task.X, budget=2, seed=0, initial_indices=init, by_index=True,
                     categorical=list(task.categorical) or None)
    finally:
        del opt.route  # back to the method
    return ROUTES[taken[0]].model


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old-identity", required=True, help="the previous default's identity (its runs' model field)")
    p.add_argument("--added", required=True, help="the model of the inserted (or re-modelled) route")
    p.add_argument("--root", nargs="+", default=["benchmarks/results/scoreboard"])
    p.add_argument("--check", type=int, default=0, help="re-run this many carried runs first and compare")
    p.add_argument("--added-runs", default=None, help="METHOD:IDENTITY of the added route's model run on its own")
    a = p.parse_args(argv)
    if a.added not in {r.model for r in ROUTES}:
        raise SystemExit(f"--added {a.added!r} is not a route's model; routes: {[r.model for r in ROUTES]}")
    new_id = default_identity()
    if new_id == a.old_identity:
        raise SystemExit("the current default has the old identity: nothing to carry")
    added = tuple(a.added_runs.split(":", 1)) if a.added_runs else None
    opt, routes = Optimizer(), {}
    carry: list[tuple[Path, dict]] = []
    for root in map(Path, a.root):
        for e in SCOREBOARD:
            folder = root / e.name
            recs = read_records(folder) if folder.is_dir() else []
            ok = lambda r, m, ident: r["method"] == m and r.get("model") == ident and r.get("status") == "ok"
            old = [r for r in recs if ok(r, METHOD, a.old_identity)]
            own = {(r["task"], r["seed"], r["budget"]): r for r in recs if added and ok(r, *added)}
            have = {r["key"] for r in recs}
            todo, routed = [], 0
            for r in old:
                sig = json.dumps(r["spec"], sort_keys=True)
                if sig not in routes:
                    routes[sig] = route_of(opt, r["spec"])
                src = r
                if routes[sig] == a.added:
                    routed += 1
                    src = own.get((r["task"], r["seed"], r["budget"]))
                    if src is None:
                        todo.append(r["task"])
                        continue
                if run_key(r["spec"], METHOD, r["seed"], r["budget"], new_id) not in have:
                    carry.append((folder, {**src, "method": METHOD}))
            if old:
                print(f"{folder}: {len(old)} runs of the old default, {routed} of them now routed to {a.added}; to carry "
                      f"{sum(f == folder for f, _ in carry)}; routed to {a.added} with no run of its own (run them): {len(todo)} "
                      f"({', '.join(sorted(set(todo))[:6])})")
    # the check takes the smallest tables first, K of the runs carried from the old default and K of the added route's
    by_n = sorted(carry, key=lambda fr: fr[1]["n"])
    checks = [fr for fr in by_n if fr[1].get("model") == a.old_identity][: a.check] + \
        [fr for fr in by_n if fr[1].get("model") != a.old_identity][: a.check]
    for folder, r in checks:
        again = run_one(r["spec"], METHOD, r["seed"], r["budget"], None, 1, new_id)
        if again.get("indices") != r["indices"]:
            raise SystemExit(f"{folder}: {r['task']} seed {r['seed']} decides otherwise under the new routes: not carried")
        print(f"checked: {r['task']} seed {r['seed']} (N = {r['n']}): the same {len(r['indices'])} proposals")
    for folder in sorted({f for f, _ in carry}):
        with open(folder / "runs.jsonl", "a") as fh:
            for f, r in carry:
                if f == folder:
                    fh.write(json.dumps({**r, "key": run_key(r["spec"], METHOD, r["seed"], r["budget"], new_id),
                                         "model": new_id}) + "\n")
    print(f"carried {len(carry)} runs to {new_id[:12]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
