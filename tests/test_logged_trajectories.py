
import numpy as np
import pytest
import torch

from icee_bo import training
from icee_bo.checkpoints import load_model
from icee_bo.config import TrainConfig
from icee_bo.decision import CandidateScorer
from icee_bo.data import logged_batch, logged_batches, make_batch
from icee_bo.logged_trajectories import LoggedTrajectory, load_logs, save_logs, validate_logs
from icee_bo.model import ModelConfig
from icee_bo.priors import GPPriorConfig, TablePrior

POOL = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
PI_BEHAVIOUR = np.array([0.8, 0.15, 0.05])  # logging policy over candidates 1..3
P_IMPROVE = np.array([0.2, 0.5, 0.9])  # P(c = 1 | a)


def _toy_logs(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    logs = []
    for _ in range(n):
        a = 1 + rng.choice(3, p=PI_BEHAVIOUR)
        c = rng.random() < P_IMPROVE[a - 1]
        logs.append(LoggedTrajectory(POOL, np.array([0, a]), np.array([0.0, -1.0 if c else 1.0]),
                                     np.array([1.0, PI_BEHAVIOUR[a - 1]])))
    return logs


def _policy(model):
    s = CandidateScorer(model, torch.as_tensor(POOL, dtype=torch.float32).unsqueeze(0))
    lp = s.log_scores(torch.tensor([[0]]), torch.tensor([[0.0]]))[0, 1:]
    return torch.softmax(lp, 0).numpy()


@pytest.mark.parametrize("weighting", ["importance", "none"])
def test_weighted_objective_is_unbiased_on_toy_logs(tmp_path, weighting):
    logs = validate_logs(_toy_logs())
    cfg = TrainConfig(objective="sparse", weighting=weighting, prior=GPPriorConfig(d_min=1, d_max=2),
                      model=ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1, score_rule="logit"),
                      steps=250, batch_size=32, prefixes=1, n_range=(4, 4), t_max=1, lr=1e-2, warmup=10,
                      val_every=10**6, checkpoint_every_s=1e9)
    training.train(cfg, tmp_path, progress=False, source=logged_batches(logs, cfg),
                   val_sampler=TablePrior([(POOL, np.arange(4.0))], pad_to=8))
    p = _policy(load_model(tmp_path))
    target = P_IMPROVE / P_IMPROVE.sum()  # U(a) PI(a) normalised: the unbiased answer
    biased = PI_BEHAVIOUR * P_IMPROVE / (PI_BEHAVIOUR * P_IMPROVE).sum()  # what the logger's bias gives
    if weighting == "importance":
        assert np.abs(p - target).max() < 0.08, (p, target)
    else:
        assert np.abs(p - biased).max() < 0.08, (p, biased)
        assert np.abs(p - target).max() > 0.3


def test_logs_are_refused_with_the_wrong_row(tmp_path):
    X = np.random.rand(10, 2)
    with pytest.raises(ValueError, match=r"trajectory 1, row 2: probability 1.5"):
        validate_logs([LoggedTrajectory(X, np.arange(3), np.zeros(3), np.full(3, 0.5)),
                       LoggedTrajectory(X, np.arange(3), np.zeros(3), np.array([0.5, 0.5, 1.5]))])
    with pytest.raises(ValueError, match=r"row 0: probability 0.0"):
        validate_logs([LoggedTrajectory(X, np.arange(3), np.zeros(3), np.zeros(3))])
    with pytest.raises(ValueError, match="must match"):
        validate_logs([LoggedTrajectory(X, np.arange(3), np.zeros(4))])
    with pytest.raises(ValueError, match="row 1: index 1 repeats row 0"):
        validate_logs([LoggedTrajectory(X, np.array([1, 1]), np.zeros(2))])
    with pytest.raises(ValueError, match="outside the pool"):
        validate_logs([LoggedTrajectory(X, np.array([1, 10]), np.zeros(2))])
    with pytest.warns(UserWarning, match="no recorded probabilities"):
        validate_logs([LoggedTrajectory(X, np.arange(3), np.zeros(3))])
    logs = _toy_logs(5)
    save_logs(str(tmp_path / "l.npz"), logs)
    back = load_logs(str(tmp_path / "l.npz"))
    assert len(back) == 5 and np.array_equal(back[3].index, logs[3].index)


def test_table_prior_draws_only_from_the_users_tables():
    rng = np.random.default_rng(0)
    tables = [(rng.random((40, 2)), rng.random(40)), (rng.random((30, 3)) * 5, rng.random(30) + 10)]
    prior = TablePrior(tables, pad_to=8)
    tb = prior(16, 25, torch.Generator().manual_seed(0))
    assert tb.x.shape == (16, 25, 8)
    from icee_bo.candidates import to_unit_cube

    rows = [{tuple(np.round(r, 5)): v for r, v in zip(to_unit_cube(X), y)} for X, y in tables]
    for b in range(16):
        d = int(tb.d[b])
        k = 0 if d == 2 else 1
        for i in range(25):
            key = tuple(np.round(tb.x[b, i, :d].double().numpy(), 5))
            assert key in rows[k] and rows[k][key] == pytest.approx(float(tb.f[b, i]), rel=1e-6)
        assert torch.all(tb.x[b, :, d:] == 0)
    # a training step runs on the table prior
    cfg = TrainConfig(prior=GPPriorConfig(d_min=1, d_max=3), model=ModelConfig(width=32, heads=2, history_layers=1,
                      candidate_layers=1), batch_size=4, prefixes=2, queries=8, n_range=(20, 20), t_max=10)
    batch = make_batch(cfg, 0, prior)
    assert batch.xq.shape[0] == 8
