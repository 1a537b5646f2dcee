"""Re-run committed benchmark runs on the current code and compare trajectories run by run.

    python benchmarks/check_trajectories.py benchmarks/results/v1/gp-prior-d2 --methods gp-ei random icee-greedy --limit 5

Prints, per method, how many re-runs chose exactly the committed indices. ICEE runs are only
comparable while the shipped model is the one that made the committed results.
"""

from __future__ import annotations

import argparse
import sys

from icee_bo.benchmarks import read_records, run_one


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--methods", nargs="+", required=True)
    ap.add_argument("--limit", type=int, default=5, help="runs per method")
    args = ap.parse_args(argv)
    recs = [r for r in read_records(args.folder) if r.get("status") == "ok"]
    for m in args.methods:
        mine = [r for r in recs if r["method"] == m][: args.limit]
        same = 0
        for r in mine:
            new = run_one(r["spec"], m, r["seed"], r["budget"])
            ok = new.get("indices") == r["indices"]
            same += ok
            if not ok:
                k = next((i for i, (a, b) in enumerate(zip(new.get("indices", []), r["indices"])) if a != b), None)
                print(f"  {m} {r['task']} seed {r['seed']}: differs from evaluation {None if k is None else k + 1}"
                      f" ({new.get('status')}: {new.get('error', '')})")
        print(f"{args.folder} {m}: {same}/{len(mine)} identical trajectories")
    return 0


if __name__ == "__main__":
    sys.exit(main())
