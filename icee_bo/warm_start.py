"""Start a model from another one's weights when the architectures differ only at the inputs.

A model with a larger ``d_max``, categorical flags, another value-feature set or a first-stage
scorer can begin from a trained model: every tensor of the same name and shape is copied;
the two input layers, whose columns are laid out as ``[x (d_max), active mask (d_max),
categorical flag (d_max, optional), value features]``, are copied column block by column block
into the new layout (new columns start at zero, so the new model initially computes what the
old one did on the old inputs); everything else keeps its fresh initialisation.

A model with more history layers can begin from one with fewer (function-preserving growth): the
source's history blocks are copied into the first ones, and each extra block starts as the identity
(its attention output and MLP output projections zero, so the residual stream passes unchanged). The
deeper encoder first computes exactly what the source did and trains its new capacity from there; the
history encoder's cost does not grow with the number of candidates.

A model with another candidate path (``candidate_width``, ``candidate_layers``) can begin from the source's
history encoder: the candidate path's tensors of another shape keep their fresh initialisation (with the same
width, the source's first candidate blocks, output norm and head are copied), so ``train_only = "candidates"``
can train a cheaper candidate path on a trained encoder.
"""

from __future__ import annotations

import torch

from icee_bo.errors import ConfigError
from icee_bo.model import ICEEModel, N_HIST_FEATURES

__all__ = ["warm_start"]

INPUT_LAYERS = ("cand_embed.0.weight", "hist_embed.0.weight")
IDENTITY_OUTPUTS = ("attn.o.weight", "attn.o.bias", "mlp.proj.weight", "mlp.proj.bias")  # zero: a block adds nothing


def _feature_map(old: str, new: str) -> list[list[int]]:
    """For each new value feature, the old features whose weights it takes (summed)."""
    if old == new:
        return [[i] for i in range(N_HIST_FEATURES[new])]
    if old == "z+rank" and new == "rank":
        # normal score <- z and the old normal score (z is close to it for Gaussian values);
        # the score gap, best flag and history size <- their z-based counterparts
        return [[0, 4], [1], [2], [3]]
    if old == "z" and new == "rank":
        return [[0], [1], [2], [3]]
    if old == "z" and new == "z+rank":
        return [[0], [1], [2], [3], []]
    if old == "z+rank" and new == "robust+rank":  # the robust z-score takes the z-score's weights
        return [[0], [1], [2], [3], [4]]
    raise ConfigError(f"Cannot warm-start value features {new!r} from {old!r}")


def _blocks(cfg) -> list[tuple[str, int]]:
    D = cfg.d_max
    return [("x", D), ("mask", D)] + ([("cat", D)] if cfg.categorical else [])


def warm_start(model: ICEEModel, source: ICEEModel) -> list[str]:
    """Copy ``source``'s weights into ``model`` (in place) where they fit; see the module docstring.

    Args:
        model: the new model (freshly initialised).
        source: a trained model with ``width``, ``heads`` and ``mlp_ratio`` equal to ``model``'s,
            ``history_layers`` and ``d_max`` no larger (its candidate path may differ).

    Returns:
        The names of ``model``'s tensors that kept their fresh initialisation.

    Raises:
        ConfigError: the architectures differ beyond the inputs.
    """
    a, b = source.cfg, model.cfg
    for k in ("width", "heads", "mlp_ratio"):
        if getattr(a, k) != getattr(b, k):
            raise ConfigError(f"Cannot warm-start: {k} differs ({getattr(a, k)} in the source, {getattr(b, k)} here)")
    if a.history_layers > b.history_layers:
        raise ConfigError(f"Cannot warm-start {b.history_layers} history layers from {a.history_layers}: "
                          "a model can grow, not shrink")
    if a.d_max > b.d_max:
        raise ConfigError(f"Cannot warm-start a d_max={b.d_max} model from a d_max={a.d_max} one")
    old, new = source.state_dict(), model.state_dict()
    fresh = []
    with torch.no_grad():
        for name, t in new.items():
            if name in INPUT_LAYERS and old[name].shape[0] == t.shape[0]:  # (a narrower candidate path: fresh)
                w_old = old[name]
                out = torch.zeros_like(t)
                src = dict(zip([n for n, _ in _blocks(a)], range(0, 3 * a.d_max, a.d_max)))
                dst = dict(zip([n for n, _ in _blocks(b)], range(0, 3 * b.d_max, b.d_max)))
                for blk, start in src.items():
                    if blk in dst:
                        out[:, dst[blk]: dst[blk] + a.d_max] = w_old[:, start: start + a.d_max]
                if name.startswith("hist"):
                    o0, n0 = len(src) * a.d_max, len(dst) * b.d_max
                    for j, olds in enumerate(_feature_map(a.value_features, b.value_features)):
                        for i in olds:
                            out[:, n0 + j] += w_old[:, o0 + i]
                t.copy_(out)
            elif name in old and old[name].shape == t.shape:
                t.copy_(old[name])
            else:
                fresh.append(name)
                if name.startswith("hist_blocks.") and name.split(".", 2)[2] in IDENTITY_OUTPUTS:
                    t.zero_()  # an extra history block (index >= the source's count) starts as the identity
    return fresh
