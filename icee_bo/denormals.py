"""Denormal floats flushed to zero, for training and for decisions.

Attention weights of far keys underflow into denormal floats (below ``torch.finfo(float32).tiny``), and x86
arithmetic on them is many times slower. Flushing them to zero (``torch.set_flush_denormal``) changes a weight
by less than 1.2e-38, and it is 1.07-1.21x a training step (``benchmarks/results/speed/training.md``) and
1.15-1.18x a 2-D decision at N = 1,024 (``benchmarks/results/speed/speed.md``, stop 29). The mode belongs to
the calling thread: torch's other intra-op threads keep theirs.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch

__all__ = ["flush_denormals", "flushing_denormals"]


_SMALL = 1e-300  # a module constant, so the product below is computed at run time, not folded at compile time


def flushing_denormals() -> bool:
    """Whether this thread's CPU flushes denormal floats to zero (a product that would be one reads 0).

    A Python float product runs on the same thread's floating-point unit, under the same mode, in about 0.1 us
    (two torch tensors took about 10 us): this is checked on every decision."""
    return _SMALL * 1e-10 == 0.0


@contextmanager
def flush_denormals():
    """Run the block with denormal floats flushed to zero on this thread, restoring the previous setting after
    (a CPU without the mode runs the block unchanged)."""
    if flushing_denormals() or not torch.set_flush_denormal(True):  # already on, or a CPU without the mode
        yield
        return
    try:
        yield
    finally:
        torch.set_flush_denormal(False)
