#!/usr/bin/env bash
# The exact commands that produced benchmarks/results/v1/ (on the 2-core CPU machine, after
# installing with: pip install -c constraints.txt -e ".[benchmarks]").
set -euo pipefail
cd "$(dirname "$0")/.."
R=benchmarks/results/v1
M="icee-greedy icee-sample gp-ei random"

# core engine benchmark: GP-prior functions (in distribution), N = 1024, budget 50
icee-bo bench --suite gp-prior --dims 2 --tasks 50 --budget 50 --methods $M --out $R/gp-prior-d2 --jobs 2 --no-progress
icee-bo bench --suite gp-prior --dims 4 --tasks 30 --budget 50 --methods $M --out $R/gp-prior-d4 --jobs 2 --no-progress
icee-bo bench --suite gp-prior --dims 6 --tasks 30 --budget 50 --methods $M --out $R/gp-prior-d6 --jobs 2 --no-progress
icee-bo bench --suite gp-prior --dims 8 --tasks 20 --budget 50 --methods $M --out $R/gp-prior-d8 --jobs 1 --no-progress
# BoTorch test functions on 1024 random candidates, standard dimensions, 5 seeds (pool and first point per seed)
icee-bo bench --suite synthetic --standard-dims-only --seeds 0 1 2 3 4 --budget 50 --methods $M --out $R/synthetic --jobs 2 --no-progress
# ... and at all dimensions (d = 4, 8 variants too): the standard-dimension runs were copied in first
mkdir -p $R/synthetic-all-dims && cp $R/synthetic/runs.jsonl* $R/synthetic-all-dims/
icee-bo bench --suite synthetic --seeds 0 1 2 3 4 --budget 50 --methods $M --out $R/synthetic-all-dims --jobs 2 --no-progress
# decision time against N and t, ICEE beside GP-EI, one process, nothing else running
icee-bo scale --methods icee-greedy gp-ei --out $R/scale.json
# real tabular HPO, budget 100 (ICEE in greedy mode only, for time): all 8 HPOBench datasets x 5 seeds;
# all 4 FCNet datasets x 5 seeds (seeds 0-1 first, then the same command with 0-4 resumed into the folder)
icee-bo bench --suite hpobench --seeds 0 1 2 3 4 --budget 100 --methods icee-greedy gp-ei random --out $R/hpobench --jobs 2 --no-progress
icee-bo bench --suite fcnet --seeds 0 1 2 3 4 --budget 100 --methods icee-greedy gp-ei random --out $R/fcnet --jobs 2 --no-progress
# batch proposals and ICEE vs ICEE-biased on logs
python benchmarks/batch_study.py --out $R/batch-gp-prior-d2
python benchmarks/batch_study.py --mode sample --out $R/batch-gp-prior-d2-sample-mode
python benchmarks/logs_bias.py --out $R/logs-bias --steps 300 --trajectories 1024 --tasks 30
