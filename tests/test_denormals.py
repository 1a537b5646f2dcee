"""Attention weights stay out of the denormal range, where x86 arithmetic is many times slower
(issue 20), without changing what the softmax computes; training flushes the rest."""

import math

import pytest
import torch

from icee_bo.attention import WEIGHT_FLOOR, key_softmax
from icee_bo.training import _flushing_denormals, flush_denormals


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
            assert _flushing_denormals()
            with flush_denormals():
                pass
            assert _flushing_denormals()
        assert _flushing_denormals() == already_on
    finally:
        torch.set_flush_denormal(False)
