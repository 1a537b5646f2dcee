"""Which shipped model decides a candidate set when ``Optimizer()`` is given no model.

The shipped models differ in what they can read and in where they decide well
(``benchmarks/results/scoreboard/``, the scoreboard of issue 18):

* ``v2``: d <= 8, no categorical inputs, trained on the GP prior alone (plain, Sobol and grid
  designs); the better of the two on the scoreboard's continuous and ordinal suites.
* ``v3``: d <= 16 with categorical flags, trained on a prior mixing GP tasks with HPO-like tables.

A route is the first entry of :data:`ROUTES` that serves the candidate set (its width and whether
it has categorical columns). The routes are data, chosen on the scoreboard, not on one validation set.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

__all__ = ["Route", "ROUTES", "route_for", "routed_digest", "default_identity"]


@dataclass(frozen=True)
class Route:
    """A shipped model (``icee_bo/shipped/<model>``), the acquisition it decides by, and what it serves."""

    model: str
    acquisition: str
    d_max: int
    categorical: bool  # serves candidate sets with categorical columns

    def serves(self, d: int, categorical: bool, cascade: bool, has_first_stage: bool) -> bool:
        """Whether this route decides a set of width ``d`` (with categorical columns if
        ``categorical``); a cascade (``shortlist``) needs a model with a first stage."""
        return d <= self.d_max and (self.categorical or not categorical) and (has_first_stage or not cascade)


ROUTES = (
    Route("v2", "ei", 8, False),
    Route("v3", "ei", 16, True),
)


def route_for(d: int, categorical: bool, cascade: bool, first_stage: tuple[bool, ...], routes=ROUTES) -> int:
    """Position in ``routes`` of the first route that serves the set (``first_stage``: whether each
    route's model has a first stage). The last route serves everything its model can read."""
    for i, r in enumerate(routes):
        if r.serves(d, categorical, cascade, first_stage[i]):
            return i
    return len(routes) - 1


def routed_digest(digests) -> str:
    """The identity of a routed optimiser: the SHA-256 of its routes' weight digests, in order."""
    return hashlib.sha256("".join(digests).encode()).hexdigest()


def default_identity(routes=ROUTES) -> str:
    """:func:`routed_digest` of the shipped default, from the checkpoints' configs (no weights loaded)."""
    from icee_bo.checkpoints import read_config, shipped_model_path

    return routed_digest(read_config(shipped_model_path(r.model))["weights_sha256"] for r in routes)
