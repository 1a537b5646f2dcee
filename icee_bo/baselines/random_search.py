"""Random search over the unevaluated candidates."""

from __future__ import annotations

import numpy as np

from icee_bo.errors import InputError
from icee_bo.core.minimize import MinimizeMixin

__all__ = ["RandomSearch"]


class RandomSearch(MinimizeMixin):
    """Uniform random choice among the candidates not yet evaluated or pending.

    Example:
        >>> import numpy as np
        >>> from icee_bo.baselines import RandomSearch
        >>> res = RandomSearch().minimize(lambda x: float(x[0]), np.eye(4), budget=4, seed=0)
        >>> sorted(res.indices.tolist())
        [0, 1, 2, 3]
    """

    name = "random"
    d_max = None

    def prepare(self, X: np.ndarray) -> None:
        """Random search keeps no per-candidate-set state."""
        return None

    def propose(self, state, history, q, rng):
        free = np.nonzero(~history.excluded)[0]
        if len(free) < q:
            raise InputError(f"Asked for {q} points but only {len(free)} candidates remain")
        return rng.choice(free, size=q, replace=False)
