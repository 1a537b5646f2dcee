#!/usr/bin/env bash
# The gp-prior d=2 and d=4 suites (30 functions, N=1024, budget 50) for each ablation checkpoint,
# greedy on the PI head and on the EI head (same tasks and first points as the committed tables).
# Usage: bash benchmarks/ablation_bench.sh runs/ablation/b-piei-sampled [...]
set -euo pipefail
for run in "$@"; do
  name=$(basename "$run")
  for d in 2 4; do
    OMP_NUM_THREADS=1 icee-bo bench --suite gp-prior --dims $d --tasks 30 --budget 50 \
      --methods icee-greedy-pi icee-greedy-ei --model "$run" --out "runs/abl-bench/$name-d$d" --no-progress > /dev/null
  done
done
