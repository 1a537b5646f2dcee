# Shared by run_v2.sh and run_v3.sh (sourced from the repository root).
R=benchmarks/results
ORACLES="oracle-pi oracle-ei oracle-ucb"
J="--jobs 2 --no-progress"
seed_from() {  # copy the non-ICEE runs of an earlier results folder ($1) into a new one ($2)
  mkdir -p "$2"; [ -f "$2/runs.jsonl" ] || python -c "
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if not r['method'].startswith('icee'):
        print(line, end='')" "$1/runs.jsonl" > "$2/runs.jsonl"
}
