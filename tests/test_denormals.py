"""Decisions flush denormal floats to zero (issue 20): faster, the same scores, and the caller's
setting is restored."""

import contextlib

import torch

import icee_bo.decision as decision
from icee_bo.checkpoints import load_model, shipped_model_path
from icee_bo.decision import CandidateScorer, _flushing_denormals, flush_denormals
from icee_bo.priors import GPPriorConfig, sample_gp_tasks
from icee_bo.routing import ROUTES


def test_flush_denormals_restores_the_callers_setting():
    assert not _flushing_denormals()
    with flush_denormals():
        assert _flushing_denormals()
        with flush_denormals():  # nested: the inner block leaves it on for the outer one
            pass
        assert _flushing_denormals()
    assert not _flushing_denormals()
    torch.set_flush_denormal(True)
    try:
        with flush_denormals():
            pass
        assert _flushing_denormals()  # a caller who had it on keeps it on
    finally:
        torch.set_flush_denormal(False)


def test_scores_are_those_of_the_unflushed_path_and_computed_flushed(monkeypatch):
    model = load_model(shipped_model_path(ROUTES[-1].model))
    tasks = sample_gp_tasks(GPPriorConfig(d_min=2, d_max=2, pad_to=8), 2, 512, torch.Generator().manual_seed(0))
    scorer = CandidateScorer(model, tasks.x[:, :, :2], acquisition=model.cfg.acquisition, threads=1)
    idx = torch.stack([torch.randperm(512, generator=torch.Generator().manual_seed(k))[:60] for k in range(2)])
    y = tasks.y.gather(1, idx).double()
    seen = []
    score = model.score
    monkeypatch.setattr(model, "score", lambda *a: (seen.append(_flushing_denormals()), score(*a))[1])
    flushed = scorer.log_scores(idx, y)
    monkeypatch.setattr(decision, "flush_denormals", contextlib.nullcontext)
    plain = scorer.log_scores(idx, y)
    assert seen == [True, False]
    assert torch.equal(flushed, plain) or float((flushed - plain).abs().max()) < 1e-6
    assert not _flushing_denormals()
