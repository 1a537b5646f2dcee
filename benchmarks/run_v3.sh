#!/usr/bin/env bash
# The commands behind benchmarks/results/v3/ (the d_max = 16 model with categorical flags, rank-only
# value features and the cascade), on the 2-core CPU machine, after:
#   pip install -c constraints.txt -e ".[benchmarks]"
#
# GP-EI, random-search and oracle runs are not rerun where the committed v2 folders hold them: their
# records (same tasks, seeds, first points and budgets; run keys without a model) are copied in first,
# and `icee-bo bench` skips finished runs. FCNet's GP-EI runs are reused too: GP-EI there saw the v2
# encoding (8 columns, the two binary activation choices merged into one 4-level column); ICEE now
# reads the 9 hyperparameters as 9 columns, 3 of them flagged categorical.
set -euo pipefail
cd "$(dirname "$0")/.."
source benchmarks/common.sh
V=$R/v3
ICEE="icee-greedy icee-greedy-fast"  # icee-greedy: the default, the exact path
mkdir -p $V
# timing first, on the quiet machine: ICEE's exact path and cascade beside GP-EI (one process)
icee-bo scale --methods icee-greedy-exact icee-greedy-fast gp-ei --ns 1024 10000 100000 --ts 50 --t 50 --out $V/scale-d2-t50.json
icee-bo scale --methods icee-greedy-exact icee-greedy-fast gp-ei --ns 100000 1000000 --ts 100 --t 100 --n 1024 --repeats 3 \
  --campaign-n 100000 --campaign-steps 100 --out $V/scale-d2-t100.json
icee-bo scale --methods icee-greedy-exact icee-greedy-fast gp-ei --d 8 --ns 1024 100000 --ts 50 --t 50 --out $V/scale-d8.json
# GP prior, N = 1024, budget 50
for d in 2 4 6 8; do
  n=30; [ $d = 2 ] && n=50
  seed_from $R/v2/gp-prior-d$d $V/gp-prior-d$d
  icee-bo bench --suite gp-prior --dims $d --tasks $n --budget 50 --out $V/gp-prior-d$d $J \
    --methods $ICEE gp-ei random $ORACLES || echo "(some runs failed; see runs.jsonl)"
done
# beyond the v2 model's d_max
icee-bo bench --suite gp-prior --dims 12 --tasks 10 --budget 50 --out $V/gp-prior-d12 $J \
  --methods icee-greedy gp-ei random || echo "(some runs failed; see runs.jsonl)"
# the same 2-D functions observed through a log and a 4th power (regret on the original values)
for v in log power; do
  seed_from $R/v2/gp-prior-d2-$v $V/gp-prior-d2-$v
  icee-bo bench --suite gp-prior --dims 2 --tasks 30 --budget 50 --variant $v --out $V/gp-prior-d2-$v $J \
    --methods icee-greedy gp-ei random
done
# BoTorch test functions, all dimensions, 5 seeds
seed_from $R/v2/synthetic-all-dims $V/synthetic-all-dims
icee-bo bench --suite synthetic --seeds 0 1 2 3 4 --budget 50 --methods icee-greedy gp-ei random --out $V/synthetic-all-dims $J || echo "(some runs failed; see runs.jsonl)"
# real tables, budget 100
for s in hpobench fcnet nasbench201; do
  seed_from $R/v2/$s $V/$s
  icee-bo bench --suite $s --seeds 0 1 2 3 4 --budget 100 --methods $ICEE gp-ei random --out $V/$s $J || echo "(some runs failed; see runs.jsonl)"
done
# noisy tables (one table seed per evaluation): HPOBench 3 seeds, FCNet 2 seeds (GP-EI takes up to 280 s
# per FCNet run); GP-EI and random on HPOBench were run first, in the background, by
#   nice -n 19 icee-bo bench --suite hpobench --noisy --seeds 0 1 2 --budget 100 --methods gp-ei random --out $V/hpobench-noisy
icee-bo bench --suite hpobench --noisy --seeds 0 1 2 --budget 100 --methods icee-greedy gp-ei random --out $V/hpobench-noisy $J
icee-bo bench --suite fcnet --noisy --seeds 0 1 --budget 100 --methods icee-greedy gp-ei random --out $V/fcnet-noisy $J
# the prior mix: held-out validation of v2, v2 read through the v3 inputs, and the v3 run's two checkpoints
icee-bo train --config configs/ablation/v3-warmstart-4steps.toml --out runs/v3-warmstart-4steps
python benchmarks/validation_table.py models/v2 runs/v3-warmstart-4steps/best models/v3-main runs/default-v3 > $V/validation.md
# top-K recall of the cascade's first stage along exact-path runs
python benchmarks/cascade_recall.py --dims 2 --tasks 20 --out $V/cascade-recall-d2.json
python benchmarks/cascade_recall.py --dims 8 --tasks 20 --out $V/cascade-recall-d8.json
python benchmarks/cascade_recall.py --suite hpobench --seeds 0 --budget 100 --out $V/cascade-recall-hpobench.json
python benchmarks/headline.py $V icee-greedy icee-greedy-fast > $V/headline.md
python benchmarks/speed_table.py $V/scale-d2-t50.json $V/scale-d2-t100.json $V/scale-d8.json > $V/speed.md
python benchmarks/invariance.py $V/gp-prior-d2 $V/gp-prior-d2-log $V/gp-prior-d2-power > $V/invariance.md
python benchmarks/batched_campaigns.py --bs 1 64 1024 --n 1024 --t 50 --out $V/batched-cpu.json
