"""Speed table from ``icee-bo scale`` JSON files: GP-EI against ICEE's exact path and cascade.

    python benchmarks/speed_table.py benchmarks/results/v3/scale-d2-t50.json benchmarks/results/v3/scale-d2-t100.json \
        benchmarks/results/v3/scale-d8.json
"""

from __future__ import annotations

import json
import sys


def table(paths: list[str]) -> str:
    lines = ["| d | N | t | GP-EI (ms) | ICEE exact (ms) | GP-EI / exact | ICEE cascade (ms) | GP-EI / cascade |",
             "|---|---|---|---|---|---|---|---|"]
    for path in paths:
        data = json.load(open(path))
        cells: dict = {}
        for r in data["rows"]:  # the last measurement of a (N, t) pair wins, as in the file's ratios
            cells.setdefault((r["n"], r["t"]), {})[r["method"]] = r["seconds"]
        for (n, t), v in sorted(cells.items()):
            # the exact path: icee-greedy-exact, or the default icee-greedy (Optimizer() takes the exact path)
            gp, ex, fa = v.get("gp-ei"), v.get("icee-greedy-exact", v.get("icee-greedy")), v.get("icee-greedy-fast")
            ms = lambda x: "-" if x is None else f"{x * 1e3:.1f}"
            ratio = lambda a, b: "-" if a is None or b is None else f"{a / b:.1f}x"
            lines.append(f"| {data['d']} | {n} | {t} | {ms(gp)} | {ms(ex)} | {ratio(gp, ex)} | {ms(fa)} | {ratio(gp, fa)} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table(sys.argv[1:]))
