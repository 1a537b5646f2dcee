#!/usr/bin/env bash
# The commands behind benchmarks/results/v2/ (the model shipped with the EI head), on the 2-core CPU
# machine, after: pip install -c constraints.txt -e ".[benchmarks]".
#
# GP-EI and random-search runs are not rerun where the committed v1 folders hold them: their records
# (same tasks, seeds, first points and budgets; run keys without a model) are copied in first, and
# `icee-bo bench` skips finished runs. Their trajectories on the new loop were checked against the
# committed ones (benchmarks/check_trajectories.py: identical on gp-prior d=2 4/4, synthetic 4/4,
# random and the old ICEE model everywhere; GP-EI on HPOBench 1/3 identical, the other two diverge
# after evaluation 69 and 95, from the float64 standardisation now done before BoTorch's).
set -euo pipefail
cd "$(dirname "$0")/.."
source benchmarks/common.sh
V=$R/v2
mkdir -p $V
# timing first, on the quiet machine: ICEE beside GP-EI (one process), then ICEE with 1 and 2 threads
icee-bo scale --methods icee-greedy gp-ei --ns 100 1000 10000 100000 --ts 10 50 100 200 --out $V/scale.json
for th in 1 2; do
  icee-bo scale --methods icee-greedy --ns 1024 8192 32768 100000 --ts 50 --threads $th --out $V/scale-threads-$th.json
done
icee-bo scale --methods icee-greedy gp-ei --d 8 --ns 1024 --ts 50 --out $V/scale-d8.json
# GP prior, N = 1024, budget 50: the default ICEE (greedy, its default acquisition = EI), its PI head, oracles
for d in 2 4; do
  n=30; [ $d = 2 ] && n=50
  seed_from $R/v1/gp-prior-d$d $V/gp-prior-d$d
  icee-bo bench --suite gp-prior --dims $d --tasks $n --budget 50 --out $V/gp-prior-d$d $J \
    --methods icee-greedy icee-greedy-pi gp-ei random $ORACLES || echo "(some runs failed; see runs.jsonl)"
done
# the same 2-D functions observed through a log and a 4th power (regret on the original values)
for v in log power; do
  icee-bo bench --suite gp-prior --dims 2 --tasks 30 --budget 50 --variant $v --out $V/gp-prior-d2-$v $J \
    --methods icee-greedy gp-ei random
done
for d in 6 8; do
  seed_from $R/v1/gp-prior-d$d $V/gp-prior-d$d
  icee-bo bench --suite gp-prior --dims $d --tasks 30 --budget 50 --out $V/gp-prior-d$d $J \
    --methods icee-greedy icee-greedy-pi gp-ei random $ORACLES || echo "(some runs failed; see runs.jsonl)"
done
# BoTorch test functions, all dimensions, 5 seeds
seed_from $R/v1/synthetic-all-dims $V/synthetic-all-dims
icee-bo bench --suite synthetic --seeds 0 1 2 3 4 --budget 50 --methods icee-greedy gp-ei random --out $V/synthetic-all-dims $J || echo "(some runs failed; see runs.jsonl)"
# real tables, budget 100
seed_from $R/v1/hpobench $V/hpobench
icee-bo bench --suite hpobench --seeds 0 1 2 3 4 --budget 100 --methods icee-greedy gp-ei random --out $V/hpobench $J || echo "(some runs failed; see runs.jsonl)"
seed_from $R/v1/fcnet $V/fcnet
icee-bo bench --suite fcnet --seeds 0 1 2 3 4 --budget 100 --methods icee-greedy gp-ei random --out $V/fcnet $J || echo "(some runs failed; see runs.jsonl)"
icee-bo bench --suite nasbench201 --seeds 0 1 2 3 4 --budget 100 --methods icee-greedy gp-ei random --out $V/nasbench201 $J || echo "(some runs failed; see runs.jsonl)"
