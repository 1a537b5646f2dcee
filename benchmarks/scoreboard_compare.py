"""Compare several (model, acquisition) configurations on the scoreboard cells they all have.

    python benchmarks/scoreboard_compare.py v2-PI=models/v2:pi v2-EI=models/v2:ei v3-EI=v3:ei v3-PI=v3:pi [--full]

For each configuration: the geometric mean of its ratio to GP-EI and to TPE over the suite-budget
cells that every configuration has (a suite a model cannot read is left out for all), the worst
cell, and the cells above 1; then, per suite, which configuration has the lowest mean ratio.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from icee_bo.benchmarks.scoreboard import parse_config, scoreboard_table


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="+", type=parse_config, help="LABEL=MODEL:ACQUISITION (MODEL 'default' for Optimizer())")
    p.add_argument("--full", action="store_true")
    p.add_argument("--root", default="benchmarks/results/scoreboard")
    a = p.parse_args(argv)
    cells = {}
    for label, model, acq in a.configs:
        _, summary = scoreboard_table(a.root, model, acq, quick=not a.full)
        cells[label] = {peer: {(s, b): r for s, b, r in v["ratios"]} for peer, v in summary.items()}
    common = set.intersection(*(set(v["gp-ei"]) for v in cells.values()))
    print(f"{len(common)} common suite-budget cells: {sorted({s for s, _ in common})}\n")
    print("| configuration | geomean vs GP-EI | worst vs GP-EI | cells > 1 (GP-EI) | geomean vs TPE | worst vs TPE | cells > 1 (TPE) |")
    print("|---|---|---|---|---|---|---|")
    for label, v in cells.items():
        row = []
        for peer in ("gp-ei", "tpe"):
            rs = [v[peer][k] for k in common]
            worst = max(common, key=lambda k: v[peer][k])
            row += [f"{math.exp(np.mean(np.log(rs))):.2f}", f"{v[peer][worst]:.2f} ({worst[0]} @ {worst[1]})",
                    str(sum(r > 1 for r in rs))]
        print(f"| {label} | " + " | ".join(row) + " |")
    print("\n| suite | " + " | ".join(cells) + " | best |")
    print("|---|" + "---|" * (len(cells) + 1))
    for suite in sorted({s for s, _ in common}):
        g = {lab: math.exp(np.mean([math.log(v["gp-ei"][k]) for k in common if k[0] == suite])) for lab, v in cells.items()}
        print(f"| {suite} | " + " | ".join(f"{x:.2f}" for x in g.values()) + f" | {min(g, key=g.get)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
