#!/usr/bin/env bash
# Extra paired evidence for the v2 -> v10 route decision (issue 18, stop 26): more GP-prior functions (100 per d
# instead of the scoreboard's 30) and the test functions on Sobol candidates (the scoreboard uses random ones).
# ICEE runs only: compare them run by run with
#   python benchmarks/paired_compare.py v2=models/v2:pi v10=MODEL:pi --root benchmarks/results/scoreboard/experiments/v10-extra --suites gp-d4 gp-d8 synthetic [--dims 3 4 6 8]
#   usage: bash benchmarks/results/scoreboard/experiments/v10-extra/run.sh MODEL [MODEL ...]
set -euo pipefail
R=benchmarks/results/scoreboard/experiments/v10-extra
export OMP_NUM_THREADS=1
for M in "$@"; do
  icee-bo bench --suite gp-prior --dims 4 --tasks 100 --budget 50 --seeds 0 --methods icee-greedy-pi --model "$M" --out $R/gp-d4 --no-progress
  icee-bo bench --suite gp-prior --dims 8 --tasks 100 --budget 50 --seeds 0 --methods icee-greedy-pi --model "$M" --out $R/gp-d8 --no-progress
  icee-bo bench --suite synthetic --design sobol --budget 50 --seeds 0 1 2 3 4 --methods icee-greedy-pi --model "$M" --out $R/synthetic --no-progress
done
