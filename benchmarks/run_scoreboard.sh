#!/usr/bin/env bash
# The commands behind benchmarks/results/scoreboard/ and benchmarks/results/optuna/ (issues 18, 19), on
# the 2-core CPU machine, after
#   pip install -c constraints.txt -e ".[benchmarks]"
# Runs are cached in <suite>/runs.jsonl.gz (+ runs.jsonl for new ones): GP-EI and random were seeded
# from the committed v3 folders, TPE computed once; each configuration costs only its own ICEE runs,
# and a rerun of this script only prints the tables.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
S=benchmarks/results/scoreboard
# the quick form: every gp-prior function and 5 seeds of the synthetic suite (cheap), 1 seed of the tables
for cfg in "models/v2 pi v2-PI" "models/v2 ei v2-EI" "icee_bo/shipped/v3 ei v3-EI" "icee_bo/shipped/v3 pi v3-PI"; do
  set -- $cfg
  python benchmarks/scoreboard.py --model $1 --acquisition $2 --label $3 > $S/quick-$3.md
done
# the shipped default, Optimizer() (routed; icee_bo/routing.py)
python benchmarks/scoreboard.py --label "shipped default Optimizer()" > $S/quick-default.md
python benchmarks/scoreboard_compare.py v2-PI=models/v2:pi v2-EI=models/v2:ei v3-EI=icee_bo/shipped/v3:ei \
  v3-PI=icee_bo/shipped/v3:pi default=default:default > $S/compare.md
python benchmarks/oracle_ratio.py > $S/oracle.md
# through Optuna (issue 19): ICEESampler against TPESampler, GPSampler and RandomSampler
python benchmarks/optuna_bench.py --out benchmarks/results/optuna --seeds 0 1 2 3 4 --budget 50 > benchmarks/results/optuna/table.md
python benchmarks/scoreboard.py --full --suites hpobench --label "shipped default Optimizer()" > $S/full-default-hpobench.md
