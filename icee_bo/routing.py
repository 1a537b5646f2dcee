"""Which shipped model decides a candidate set when ``Optimizer()`` is given no model.

The shipped models differ in what they can read and in where they decide well:

* ``v10``: d <= 8, v2's design trained longer on the GP prior with quadratic bowls whose minima lie
  inside the cube (``configs/long/v10-inside.toml``), robust z-score and rank value features; it has
  no categorical inputs, so it reads a categorical column's level codes (``0..L-1`` in the levels'
  order, scaled to ``[0, 1]``) as an ordered coordinate;
* ``v3``: d <= 16 with categorical flags, trained on a prior mixing GP tasks with HPO-like tables,
  rank-only value features (decisions invariant to every increasing transform of y);
* ``v10-s27067``: the same training run at step 27,067 (the shipped ``v10`` is its step 18,405), whose EI
  head (a learned log-EI regression, trained on every candidate) went on improving while its PI policy did not;
* ``v17``: the shipped v10 widened to 16 columns with categorical flags and trained on, on v10's prior plus
  HPO-like tables and spaces whose every column takes few levels, categorical ones among them
  (``configs/long/v17-v10-categorical.toml``); like v3 it reads a categorical column by match and mismatch,
  so relabelling its levels changes no decision;
* ``v18``: v17 (step 2,000) trained on for 2,669 steps more (about 55 minutes of one core) on v17's prior with
  30% of the tasks' values rounded down to 4-64 equal steps of their range and labelled by strict improvement
  (``configs/long/v18-plateaus.toml``): plateaus of tied values, which cross-validated scores have and GP draws
  never do;
* ``v19``: v18 trained on (from its step 8,000) for 6,000 steps (about 2.4 hours of one core) on v18's prior with d
  drawn uniformly from 5-16 and noise on 30% of the tasks (``configs/long/v19-wide.toml``);
* ``v2``: v10's start, the previous model of its route (``Optimizer(model="v2")``).

Chosen on the scoreboard (``benchmarks/results/scoreboard/``, issue 18) together with the held-out
table of issue 18, not on one validation set. Numeric sets of 3 to 8 dimensions, continuous or
tables, go to v10's PI policy (the paper's): run by run it has 0.26 / 0.40 / 0.65 of v2's regret at
10 / 25 / 50 evaluations on the 3-8-D test functions (Sobol candidates), about parity on GP functions
(``benchmarks/results/scoreboard/v10-route.md``), and on HPOBench's numeric tables 0.18 / 0.49 / 0.47 /
0.47 of GP-EI's regret at 10 / 25 / 50 / 100 where v3's EI head had 0.98 / 1.35 / 1.25 / 1.15.
Sets of 3-8 columns whose categorical columns have at most 3 levels go to v10 too, their codes read as
coordinates: on the scikit-learn grids v10 had 0.44 / 0.76 / 0.81 / 0.80 of TPE's regret at 10 / 25 / 50 /
100 evaluations where v3's EI head had 0.74 / 0.88 / 1.43 / 1.46, and it kept the lead with every
categorical column's levels relabelled at random (0.30 / 0.55 / 0.68 / 0.31 against 0.93 / 0.57 / 1.00 /
0.91), so it does not win by the levels' order; with 5 levels in every column (NAS-Bench-201) it was
better early and worse from 50 evaluations on (``benchmarks/results/scoreboard/categorical-route.md``).
A relabelling of the levels changes v10's decisions (v3's are invariant to it): ``Optimizer(model="v3")``
keeps that invariance.
Numeric 2-D sets (no categorical column), continuous or grids, go to v10-s27067's EI head: run by run it has 0.88 /
0.76 / 0.96 of v3's regret at 10 / 25 / 50 evaluations on 100 GP functions and 0.76 / 0.90 / 0.96 on the 2-D
test functions, but 1.60 / 1.42 / 0.86 on 30 noisy GP functions (``categorical-route.md``, "2-D"). The
shipped v10's PI policy was worse in 2-D (1.60x and, with noise, 3.79x v3's regret at 10 on GP functions),
and so is v10-s27067's: it settles by its first incumbent and does not leave. Since stop 36 it also decides numeric
2-D grids: on the 2-D test functions' 16 x 16 lattices (``grid-d2``, 60 runs) it has 0.55 / 0.83 / 0.92 of v3's
regret run by run at 10 / 25 / 50 evaluations (27-15, 13-5, 6-1), and 0.40 / 0.66 / 0.87 on 32 x 32 lattices
(``benchmarks/results/scoreboard/grid-2d-route.md``).
Sets of 3-8 columns with a categorical column of 4 or more levels (on four grids with such a column v10, reading
the codes, had 2.2x v3's regret at 25) go to v18's PI policy. Its start, v17 (which took the route in stop 33
from v3's EI head, with 0.12 / 0.49 / 0.31 / 0.71 of its regret at 10 / 25 / 50 / 100 evaluations run by run on
the four-level grids), could walk a plateau of tied scores for a whole campaign (one fresh run ended with 521 of
1,728 configurations better; v18: none). On fresh seeds (36 distinct runs) v18 leaves 3.90 / 1.68 / 0.66 /
0.09 % of the four-level grids' configurations better than its best on average where v17 left 4.48 / 3.38 / 1.51
/ 0.99, and on the nominal grids 2.94 / 0.94 / 0.39 / 0.18 against 5.47 / 1.45 / 0.82 / 0.15; it costs on
NAS-Bench-201 (run by run 1.4-3.6x v17's regret at 25), where both stay far below GP-EI and TPE
(``benchmarks/results/scoreboard/v18-plateaus.md``).
Continuous sets of 9-16 columns (no categorical column, no grid) go to v19's PI policy: run by run it has 0.24 /
0.18 / 0.16 of v3's regret at 10 / 25 / 50 evaluations on BoTorch's test functions of 10-16 dimensions (the
``synthetic-wide`` suite, 85 runs; v3's EI head left 18% / 6.6% / 2.9% of the candidates better than its best on
average, v19 6.6% / 1.6% / 0.3%), and about parity on 16-D GP functions (0.75 / 0.94 / 0.97 on 50 fresh runs; 3.00 /
0.83 / 0.45 on the scoreboard's 10) (``benchmarks/results/scoreboard/v19-route.md``). On FCNet's 9-column tables
it had 2-6x v3's regret, so grids and tables above 8 columns stay with v3.
Everywhere else v3's EI head stays: 1-D, 2-D sets with a categorical column, grids, tables and categorical sets
above 8 dimensions, and the cascade (the v10 line has no first stage).

A route is the first entry of :data:`ROUTES` that serves the candidate set; the last serves all.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

__all__ = ["Kind", "Route", "ROUTES", "GRID_LEVELS", "kind_of", "route_for", "routed_digest", "default_identity"]


GRID_LEVELS = 32  # a column with at most this many distinct values (and repeats) is a grid's or a table's


@dataclass(frozen=True)
class Kind:
    """What routing looks at in a candidate set."""

    d: int
    categorical_levels: int  # the most levels of a column flagged categorical (0: no such column)
    grid: bool  # some ordered column takes few, repeated values (a grid or an HPO table)


def kind_of(X, cat=None) -> Kind:
    """The :class:`Kind` of the unit-cube candidates ``X`` ``(N, d)`` with categorical flags ``cat``."""
    X = np.asarray(X)
    n, d = X.shape
    flags = np.zeros(d, bool) if cat is None else np.asarray(cat, dtype=bool)
    sample = X[:: max(1, n // 4096)]  # an evenly strided sample: levels show in 4,096 rows, and 10^6 rows stay cheap
    limit = min(GRID_LEVELS, len(sample) // 2)
    grid = any(len(np.unique(sample[:, j])) <= limit for j in range(d) if not flags[j])
    levels = max((len(np.unique(X[:, j])) for j in np.nonzero(flags)[0]), default=0)  # every row: a rare level counts
    return Kind(d, levels, grid)


@dataclass(frozen=True)
class Route:
    """A shipped model (``icee_bo/shipped/<model>``), the acquisition it decides by, and what it serves."""

    model: str
    acquisition: str
    d_min: int
    d_max: int
    categorical_levels: int | None  # serves sets whose categorical columns have at most this many levels (None: any)
    grid: bool  # serves grids and tables

    def serves(self, kind: Kind, cascade: bool, has_first_stage: bool) -> bool:
        """Whether this route decides a set of this kind; a cascade (``shortlist``) needs a model
        with a first stage."""
        return (self.d_min <= kind.d <= self.d_max
                and (self.categorical_levels is None or kind.categorical_levels <= self.categorical_levels)
                and (self.grid or not kind.grid) and (has_first_stage or not cascade))


ROUTES = (
    Route("v10-s27067", "ei", 2, 2, categorical_levels=0, grid=True),
    Route("v10", "pi", 3, 8, categorical_levels=3, grid=True),
    Route("v18", "pi", 3, 8, categorical_levels=None, grid=True),
    Route("v19", "pi", 9, 16, categorical_levels=0, grid=False),
    Route("v3", "ei", 1, 16, categorical_levels=None, grid=True),
)


def route_for(kind: Kind, cascade: bool, first_stage: tuple[bool, ...], routes=ROUTES) -> int:
    """Position in ``routes`` of the first route that serves a set of this ``kind``
    (``first_stage``: whether each route's model has a first stage); the last serves all."""
    for i, r in enumerate(routes):
        if r.serves(kind, cascade, first_stage[i]):
            return i
    return len(routes) - 1


def routed_digest(digests, routes=ROUTES) -> str:
    """The identity of a routed optimiser: the SHA-256 of its routes' weight digests and rules, in order.

    The rules count as much as the weights: the same models routed otherwise (another acquisition, width
    range or kind of set, or another :data:`GRID_LEVELS`) decide otherwise, so their benchmark runs and
    saved campaigns must not pass for each other's."""
    rules = [f"{r.model}:{r.acquisition}:{r.d_min}-{r.d_max}:cat={r.categorical_levels}:grid={r.grid}" for r in routes]
    return hashlib.sha256(("".join(digests) + "|" + ";".join(rules) + f"|levels={GRID_LEVELS}").encode()).hexdigest()


def default_identity(routes=ROUTES) -> str:
    """:func:`routed_digest` of the shipped default, from the checkpoints' configs (no weights loaded)."""
    from icee_bo.checkpoints import read_config, shipped_model_path

    return routed_digest((read_config(shipped_model_path(r.model))["weights_sha256"] for r in routes), routes)
