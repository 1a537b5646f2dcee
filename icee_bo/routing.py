"""Which shipped model decides a candidate set when ``Optimizer()`` is given no model.

The shipped models differ in what they can read and in where they decide well:

* ``v10``: d <= 8, no categorical inputs, v2's design trained longer on the GP prior with quadratic
  bowls whose minima lie inside the cube (``configs/long/v10-inside.toml``), robust z-score and rank
  value features;
* ``v3``: d <= 16 with categorical flags, trained on a prior mixing GP tasks with HPO-like tables,
  rank-only value features (decisions invariant to every increasing transform of y);
* ``v2``: v10's start, the previous model of its route (``Optimizer(model="v2")``).

Chosen on the scoreboard (``benchmarks/results/scoreboard/``, issue 18) together with the held-out
table of issue 18, not on one validation set. Numeric sets of 3 to 8 dimensions, continuous or
tables, go to v10's PI policy (the paper's): run by run it has 0.26 / 0.40 / 0.65 of v2's regret at
10 / 25 / 50 evaluations on the 3-8-D test functions (Sobol candidates), about parity on GP functions
(``benchmarks/results/scoreboard/v10-route.md``), and on HPOBench's numeric tables 0.18 / 0.49 / 0.47 /
0.47 of GP-EI's regret at 10 / 25 / 50 / 100 where v3's EI head had 0.98 / 1.35 / 1.25 / 1.15.
Everywhere else v3's EI head stays: in 2-D (v10 at step 9,666 lost to it 2.4x at 10 evaluations on
GP functions, more with noise), with
categorical columns, above 8 dimensions and for the cascade (v10 has no first stage).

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
    categorical: bool  # some column is flagged categorical
    grid: bool  # some ordered column takes few, repeated values (a grid or an HPO table)


def kind_of(X, cat=None) -> Kind:
    """The :class:`Kind` of the unit-cube candidates ``X`` ``(N, d)`` with categorical flags ``cat``."""
    X = np.asarray(X)
    n, d = X.shape
    flags = np.zeros(d, bool) if cat is None else np.asarray(cat, dtype=bool)
    sample = X[:: max(1, n // 4096)]  # an evenly strided sample: levels show in 4,096 rows, and 10^6 rows stay cheap
    limit = min(GRID_LEVELS, len(sample) // 2)
    grid = any(len(np.unique(sample[:, j])) <= limit for j in range(d) if not flags[j])
    return Kind(d, bool(flags.any()), grid)


@dataclass(frozen=True)
class Route:
    """A shipped model (``icee_bo/shipped/<model>``), the acquisition it decides by, and what it serves."""

    model: str
    acquisition: str
    d_min: int
    d_max: int
    categorical: bool  # serves sets with categorical columns
    grid: bool  # serves grids and tables

    def serves(self, kind: Kind, cascade: bool, has_first_stage: bool) -> bool:
        """Whether this route decides a set of this kind; a cascade (``shortlist``) needs a model
        with a first stage."""
        return (self.d_min <= kind.d <= self.d_max and (self.categorical or not kind.categorical)
                and (self.grid or not kind.grid) and (has_first_stage or not cascade))


ROUTES = (
    Route("v10", "pi", 3, 8, categorical=False, grid=True),
    Route("v3", "ei", 1, 16, categorical=True, grid=True),
)


def route_for(kind: Kind, cascade: bool, first_stage: tuple[bool, ...], routes=ROUTES) -> int:
    """Position in ``routes`` of the first route that serves a set of this ``kind``
    (``first_stage``: whether each route's model has a first stage); the last serves all."""
    for i, r in enumerate(routes):
        if r.serves(kind, cascade, first_stage[i]):
            return i
    return len(routes) - 1


def routed_digest(digests) -> str:
    """The identity of a routed optimiser: the SHA-256 of its routes' weight digests, in order."""
    return hashlib.sha256("".join(digests).encode()).hexdigest()


def default_identity(routes=ROUTES) -> str:
    """:func:`routed_digest` of the shipped default, from the checkpoints' configs (no weights loaded)."""
    from icee_bo.checkpoints import read_config, shipped_model_path

    return routed_digest(read_config(shipped_model_path(r.model))["weights_sha256"] for r in routes)
