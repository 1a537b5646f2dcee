"""Run and print the scoreboard of one model and acquisition (icee_bo/benchmarks/scoreboard.py).

    python benchmarks/scoreboard.py --model models/v2 --acquisition pi            # quick form
    python benchmarks/scoreboard.py --model models/v2 --acquisition pi --full     # the committed tables
    python benchmarks/scoreboard.py --model models/v2 --acquisition pi --table-only

Runs go to --root (default benchmarks/results/scoreboard/<suite>/runs.jsonl); finished runs are
never repeated, so the peers (GP-EI, TPE, random) are computed once for every model. --model
omitted means the shipped default ``Optimizer()``.
"""

from __future__ import annotations

import argparse
import json
import sys

from icee_bo.benchmarks.scoreboard import PEERS, SCOREBOARD, run_scoreboard, scoreboard_table
from icee_bo.model import ACQUISITIONS, PREDICTIVE_ACQUISITIONS


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=None, help="ICEE checkpoint folder (default: the shipped default Optimizer())")
    p.add_argument("--acquisition", default=None, choices=ACQUISITIONS + PREDICTIVE_ACQUISITIONS, help="default: the model's own")
    p.add_argument("--full", action="store_true", help="every seed and task (default: the quick form)")
    p.add_argument("--suites", nargs="+", default=None, help=f"subset of {[e.name for e in SCOREBOARD]}")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--label", default=None, help="the table's title")
    p.add_argument("--table-only", action="store_true", help="print the table from the runs there are")
    p.add_argument("--summary-json", default=None, help="append the summary as one JSON line to this file")
    p.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="these seeds instead of the form's (a fresh check; pair with --root and --no-peers)")
    p.add_argument("--no-peers", action="store_true", help="ICEE runs only (for a run-by-run comparison "
                   "with benchmarks/paired_compare.py; the table needs the peers)")
    a = p.parse_args(argv)
    quick = not a.full
    if not a.table_only:
        run_scoreboard(a.root, a.model, a.acquisition, quick=quick, suites=a.suites, jobs=a.jobs,
                       log=lambda m: print(m, file=sys.stderr, flush=True), seeds=a.seeds,
                       peers=() if a.no_peers else PEERS)
        if a.no_peers:
            return 0
    table, summary = scoreboard_table(a.root, a.model, a.acquisition, quick=quick, suites=a.suites, label=a.label,
                                      seeds=a.seeds)
    print(table)
    if a.summary_json:
        with open(a.summary_json, "a") as fh:
            fh.write(json.dumps({"model": a.model, "acquisition": a.acquisition, "quick": quick,
                                 "label": a.label, "summary": summary}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
