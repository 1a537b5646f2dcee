"""Does a bf16 autocast of the candidate path keep the decisions (issue 20: at least 99% argmax agreement)?

    python benchmarks/bf16_agreement.py > benchmarks/results/speed/bf16-agreement.md

For the shipped v3 (EI head) and v2 (PI head): 8 GP-prior functions at each of d = 2, 4, 8 (N = 1,024), random
histories of t = 5, 20, 50 and 100, scored by the exact path in fp32 and with the candidate path
(``ICEEModel.score``) under CPU bf16 autocast (the attention's distance bias and softmax stay fp32 inside it).
The history encoder stays fp32 in both.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from icee_bo.checkpoints import load_model, shipped_model_path
from icee_bo.decision import CandidateScorer
from icee_bo.priors import GPPriorConfig, sample_gp_tasks


def main() -> int:
    torch.set_num_threads(1)
    print("| model | acquisition | decisions | same argmax | median score correlation | lowest |")
    print("|---|---|---|---|---|---|")
    for name, acq in (("v3", "ei"), ("v2", "pi")):
        model = load_model(shipped_model_path(name))
        agree = total = 0
        corr = []
        for d in (2, 4, 8):
            tasks = sample_gp_tasks(GPPriorConfig(d_min=d, d_max=d, pad_to=8), 8, 1024, torch.Generator().manual_seed(d))
            scorer = CandidateScorer(model, tasks.x[:, :, :d], acquisition=acq, threads=1)
            gen = torch.Generator().manual_seed(1)
            for t in (5, 20, 50, 100):
                idx = torch.stack([torch.randperm(1024, generator=gen)[:t] for _ in range(8)])
                y = tasks.y.gather(1, idx).double()
                fp32 = scorer.log_scores(idx, y)
                score = model.score
                model.score = lambda *args: _bf16(score, *args)
                try:
                    bf16 = scorer.log_scores(idx, y)
                finally:
                    del model.score
                free = torch.ones_like(fp32, dtype=torch.bool).scatter(1, idx, False)
                a = fp32.masked_fill(~free, -1e30).argmax(1)
                b = bf16.masked_fill(~free, -1e30).argmax(1)
                agree += int((a == b).sum())
                total += len(a)
                corr += [float(np.corrcoef(fp32[r][free[r]].numpy(), bf16[r][free[r]].numpy())[0, 1]) for r in range(8)]
        print(f"| {name} | {acq} | {total} | {agree}/{total} ({agree / total:.0%}) | {np.median(corr):.5f} | "
              f"{min(corr):.4f} |")
    return 0


def _bf16(score, *args):
    # the scorer's cached candidate queries (args[7]) were computed in fp32 when it was built: drop them, so
    # that the whole candidate path, its first block's query projection included, runs under the autocast
    with torch.autocast("cpu", dtype=torch.bfloat16):
        return score(*args[:7]).float()


if __name__ == "__main__":
    sys.exit(main())
