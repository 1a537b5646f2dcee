"""Which shipped model decides a candidate set when ``Optimizer()`` is given no model.

The shipped models differ in what they can read and in where they decide well:

* ``v2``: d <= 8, no categorical inputs, trained on the GP prior alone (uniform, Sobol and grid
  designs), z-score and rank value features;
* ``v3``: d <= 16 with categorical flags, trained on a prior mixing GP tasks with HPO-like tables,
  rank-only value features (decisions invariant to every increasing transform of y).

Chosen on the scoreboard (``benchmarks/results/scoreboard/``, issue 18) together with the held-out
table of issue 18, not on one validation set: on continuous sets of 3 to 8 dimensions v2's PI
policy (the paper's) beat every other shipped configuration on the classic test functions (full
scoreboard, 75 runs at 3-8-D: 0.59 / 1.82 / 1.03 of GP-EI's regret in 3-6-D and 0.35 / 0.37 / 1.03
in 8-D at 10 / 25 / 50, against v3-EI's 1.28 / 2.48 / 3.12 and 1.21 / 2.12 / 4.88; the held-out
3-8-D functions read the same way), at a small cost on GP-prior functions (d = 4: 1.41 against 1.28
on average). Everywhere else v3's EI head stays: in 2-D (EI heads beat PI heads 2-4x on GP-prior
functions), on grids and tables (columns with few repeated levels), with categorical columns and
above 8 dimensions.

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
    Route("v2", "pi", 3, 8, categorical=False, grid=False),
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
