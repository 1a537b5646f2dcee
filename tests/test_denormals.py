"""Attention weights stay out of the denormal range, where x86 arithmetic is many times slower
(issue 20), without changing what the softmax computes; training and decisions flush the rest."""

import contextlib
import math

import numpy as np
import pytest
import torch

import icee_bo.decision as decision
from icee_bo import Optimizer
from icee_bo.attention import WEIGHT_FLOOR, key_softmax
from icee_bo.decision import scoring_context
from icee_bo.denormals import flush_denormals, flushing_denormals


def _is_denormal(t: torch.Tensor) -> torch.Tensor:
    return (t != 0) & (t.abs() < torch.finfo(t.dtype).tiny)


def test_key_softmax_makes_no_denormals_and_matches_softmax():
    gen = torch.Generator().manual_seed(0)
    logits = -200.0 * torch.rand(2, 4, 300, 51, generator=gen)  # the distance bias of sharp heads: exp(-200)
    plain = torch.softmax(logits, -1)
    assert bool(_is_denormal(plain).any())  # the case this is for
    ours = key_softmax(logits)
    assert not bool(_is_denormal(ours).any())
    assert torch.allclose(ours, plain, rtol=0, atol=math.exp(-WEIGHT_FLOOR) * 51)
    assert torch.allclose(ours.sum(-1), torch.ones(2, 4, 300))


def test_key_softmax_gives_masked_keys_exactly_zero_weight():
    gen = torch.Generator().manual_seed(1)
    logits = -200.0 * torch.rand(3, 1, 5, 7, generator=gen)
    mask = torch.zeros(3, 1, 1, 7)
    mask[..., 4:] = -math.inf
    out = key_softmax(logits, mask)
    assert torch.equal(out[..., 4:], torch.zeros_like(out[..., 4:]))
    assert torch.allclose(out[..., :4], key_softmax(logits[..., :4]))


@pytest.mark.parametrize("already_on", [False, True])
def test_flush_denormals_restores_the_callers_setting(already_on):
    torch.set_flush_denormal(already_on)
    try:
        with flush_denormals():
            assert flushing_denormals()
            with flush_denormals():
                pass
            assert flushing_denormals()
        assert flushing_denormals() == already_on
    finally:
        torch.set_flush_denormal(False)


def test_decisions_flush_denormals_and_restore_the_setting(monkeypatch):
    """A decision runs with denormals flushed (far keys' weights fall into them, and x86 computes them many
    times slower); its scores match those computed without the flush, and the caller's setting is restored."""
    torch.set_flush_denormal(False)
    with scoring_context(None):
        assert flushing_denormals()
    assert not flushing_denormals()
    opt = Optimizer(model="v3")
    rng = np.random.default_rng(0)
    X = rng.random((512, 2))
    state = opt.prepare(X)
    index = rng.choice(512, size=40, replace=False)
    y = np.sin(6 * X[index]).sum(1)
    flushed = opt.log_scores(state, index, y)
    monkeypatch.setattr(decision, "flush_denormals", contextlib.nullcontext)
    plain = opt.log_scores(state, index, y)
    assert int(flushed.argmax()) == int(plain.argmax())
    assert torch.allclose(flushed, plain, rtol=0, atol=1e-5)
