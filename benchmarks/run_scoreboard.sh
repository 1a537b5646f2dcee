#!/usr/bin/env bash
# The commands behind benchmarks/results/scoreboard/ (issue 18), on the 2-core CPU machine, after
#   pip install -c constraints.txt -e ".[benchmarks]"
# Runs are cached in benchmarks/results/scoreboard/<suite>/runs.jsonl (GP-EI and random seeded from
# the committed v3 folders; TPE computed once); each configuration costs only its own ICEE runs.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
S=benchmarks/results/scoreboard
# the quick form (1 seed; 12 functions per gp suite), every shipped configuration
for cfg in "models/v2 pi v2-PI" "models/v2 ei v2-EI" "icee_bo/shipped/v3 ei v3-EI" "icee_bo/shipped/v3 pi v3-PI"; do
  set -- $cfg
  python benchmarks/scoreboard.py --model $1 --acquisition $2 --label $3 > $S/quick-$3.md
done
# the full form on the suites that are cheap to run (gp-prior d = 2, 4, 8: 50/30/30 functions; synthetic: 27 x 5)
for cfg in "models/v2 pi v2-PI" "models/v2 ei v2-EI" "icee_bo/shipped/v3 ei v3-EI" "icee_bo/shipped/v3 pi v3-PI"; do
  set -- $cfg
  python benchmarks/scoreboard.py --full --suites synthetic gp-d2 gp-d4 gp-d8 --model $1 --acquisition $2 --label $3 > $S/full-$3.md
done
python benchmarks/scoreboard_compare.py v2-PI=models/v2:pi v2-EI=models/v2:ei v3-EI=icee_bo/shipped/v3:ei \
  v3-PI=icee_bo/shipped/v3:pi > $S/compare-quick.md
python benchmarks/scoreboard_compare.py --full v2-PI=models/v2:pi v2-EI=models/v2:ei v3-EI=icee_bo/shipped/v3:ei \
  v3-PI=icee_bo/shipped/v3:pi > $S/compare-full.md
# the shipped default, Optimizer() (routed; icee_bo/routing.py), quick form on every suite
python benchmarks/scoreboard.py --label "shipped default Optimizer()" > $S/quick-default.md
# through Optuna (issue 19): ICEESampler against TPESampler, GPSampler and RandomSampler
python benchmarks/optuna_bench.py --out benchmarks/results/optuna --seeds 0 1 2 3 4 --budget 50 > benchmarks/results/optuna/table.md
python benchmarks/oracle_ratio.py > $S/oracle.md
