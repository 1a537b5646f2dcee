# Shared by run_v2.sh and run_v3.sh (sourced from the repository root).
R=benchmarks/results  # versions below it: $R/v1, $R/v2, $R/v3
ORACLES="oracle-pi oracle-ei oracle-ucb"
J="--jobs 2 --no-progress"
seed_from() {  # copy the non-ICEE runs of an earlier results folder ($1) into a new one ($2)
  mkdir -p "$2"; [ -f "$2/runs.jsonl" ] || [ -f "$2/runs.jsonl.gz" ] || python -c "
import json, sys
from icee_bo.benchmarks import read_records  # runs.jsonl.gz and/or runs.jsonl
for r in read_records(sys.argv[1]):
    if not r['method'].startswith('icee'):
        print(json.dumps(r))" "$1" > "$2/runs.jsonl"
}
