"""Held-out validation of shipped models on a GP mix and an HPO-like mix (issue 10: the prior mix).

Every model decides greedily with its default acquisition on the same fixed tasks (256 per set,
N = 256, one random first point); the number is the mean normalised regret over budgets 5..50
(the training validation AUC; lower is better). Sets:

* ``gp d<=8``: the v2 training prior (plain GP tasks, d = 1..8), the validation v2 was selected on;
* ``hpo-like d<=8``: the v3 prior's HPO-like options all on (tables with ordinal and categorical
  columns, irrelevant and warped inputs, warped outputs, heavy-tailed noise, kernel sums), d = 1..8;
* ``v3 mix d<=16``: the v3 training prior itself, d = 1..16 (models with d_max >= 16 only).

    python benchmarks/validation_table.py models/v2 icee_bo/default_model > benchmarks/results/v3/validation.md
"""

from __future__ import annotations

import dataclasses
import sys

import torch
import torch.nn.functional as F

from icee_bo.checkpoints import load_model
from icee_bo.config import TrainConfig, load_config
from icee_bo.priors import GPPrior
from icee_bo.training import validation_auc


def _padded(prior, width: int, categorical: bool):
    """The prior's tasks (drawn at its own pad_to) zero-padded to ``width`` input columns; a model
    without categorical inputs sees the categorical codes as coordinates."""
    def sample(B, n, gen):
        tb = prior(B, n, gen)
        D = tb.x.shape[-1]
        pad = lambda v, fill=0.0: None if v is None else F.pad(v, (0, width - D), value=fill)
        return dataclasses.replace(tb, x=pad(tb.x), latent=pad(tb.latent), lengthscale=pad(tb.lengthscale, float("inf")),
                                   cat=None if tb.cat is None or not categorical else F.pad(tb.cat, (0, width - D), value=False))
    return sample


def main(models: list[str]) -> str:
    v2 = load_config("configs/default-v2.toml")
    v3 = load_config("configs/default.toml")
    hpo8 = dataclasses.replace(v3.prior, d_max=8, pad_to=8, designs=("table",), irrelevant_prob=0.3, input_warp_prob=0.3,
                               warp_prob=0.5, heavy_noise_prob=0.5, noise_prob=0.5, sum_kernel_prob=0.2)
    sets = {"gp d<=8": (v2.prior, 8), "hpo-like d<=8": (hpo8, 8), "v3 mix d<=16": (v3.prior, 16)}
    lines = ["| model | " + " | ".join(sets) + " |", "|---|" + "---|" * len(sets)]
    for path in models:
        m = load_model(path)
        row = []
        for name, (prior, D) in sets.items():
            if m.cfg.d_max < D:
                row.append("-")
                continue
            cfg = TrainConfig(prior=dataclasses.replace(prior, pad_to=D) if D == prior.pad_to else prior,
                              model=dataclasses.replace(m.cfg, d_max=prior.pad_to), seed=0)
            sampler = _padded(GPPrior(prior), m.cfg.d_max, m.cfg.categorical)
            with torch.random.fork_rng(devices=[]):
                row.append(f"{validation_auc(m, cfg, sampler=sampler, acquisition=m.cfg.acquisition):.4f}")
        lines.append(f"| {path} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(main(sys.argv[1:]))
