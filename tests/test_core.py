"""The ask/tell core (issue 17): trial states, one encoder with one default shared by minimize,
Campaign and the BoTorch adapter, one registry that saves every proposer parameter."""

import inspect
import json

import numpy as np
import pytest
import torch

from icee_bo import Campaign, Optimizer
from icee_bo.baselines import GPThompson, GPUCB, RandomSearch
from icee_bo.core import registry
from icee_bo.core.asktell import SEED_DEFAULT
from icee_bo.core.encoding import LOG_DEFAULT, CandidateEncoder
from icee_bo.core.minimize import MinimizeMixin
from icee_bo.core.trials import TrialState
from icee_bo.errors import CampaignFileError, InputError
from icee_bo.model import ICEEModel, ModelConfig


def _categorical_model() -> ICEEModel:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        m = ICEEModel(ModelConfig(d_max=6, width=32, heads=2, history_layers=1, candidate_layers=1,
                                  categorical=True)).eval()
    with torch.no_grad():
        for p in m.parameters():
            p.mul_(3.0)  # scores far from ties
    return m


def _log_spaced(n=120, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = rng.random((n, 3))
    X[:, 0] = 10.0 ** rng.integers(-5, 0, n)  # a learning-rate-like column: 1e-5 .. 1e-1
    return X


def test_trial_states_follow_a_candidate():
    camp = Campaign(np.random.default_rng(0).random((10, 2)), optimizer=RandomSearch())
    camp.enqueue([3])
    assert camp.log.state_of(3) is TrialState.QUEUED
    a, b, c = camp.ask(3)
    assert a == 3 and {camp.log.state_of(i) for i in (a, b, c)} == {TrialState.PENDING}
    camp.tell(a, 1.0)
    camp.mark_failed(b)
    camp.release(c)
    assert (camp.log.state_of(a), camp.log.state_of(b), camp.log.state_of(c)) == (
        TrialState.COMPLETE, TrialState.FAILED, None)
    assert [t["status"] for t in camp.to_dict()["trials"]] == ["told", "failed"]  # the file's words


def test_one_default_for_log_and_seed():
    for f in (Campaign.__init__, MinimizeMixin.minimize, MinimizeMixin.maximize):
        params = inspect.signature(f).parameters
        assert params["log"].default == LOG_DEFAULT == "auto" and params["seed"].default == SEED_DEFAULT


def test_minimize_is_its_own_ask_tell_loop_on_a_log_spaced_column(tiny_model):
    X = _log_spaced()
    f = lambda x: float((np.log10(x[0]) + 3) ** 2 + (x[1] - 0.5) ** 2)
    opt = Optimizer(model=tiny_model)
    res = opt.minimize(f, X, budget=12)
    camp = Campaign(X, optimizer=opt)
    assert camp.log_columns == [0]
    for _ in range(12):
        (i,) = camp.ask()
        camp.tell(i, f(X[i]))
    assert res.indices.tolist() == [h["index"] for h in camp.history]


def test_minimize_and_campaign_hand_proposers_the_same_candidates():
    seen = []

    class Spy(RandomSearch):
        def prepare(self, X):
            seen.append(X.copy())

    X = _log_spaced()
    Spy().minimize(lambda x: float(x.sum()), X, budget=3)
    camp = Campaign(X, optimizer=Spy())
    camp.tell(0, 1.0)
    camp.ask()
    Spy().minimize(lambda x: float(x.sum()), X, budget=3, log=None)
    assert np.array_equal(seen[0], seen[1]) and np.allclose(seen[0][:, 0], (np.log10(X[:, 0]) + 5) / 4)
    assert not np.allclose(seen[2][:, 0], seen[0][:, 0])  # log=None: the raw scale


def test_botorch_adapter_encodes_as_the_campaign_does():
    from botorch.optim import optimize_acqf_discrete

    from icee_bo.baselines import ICEEAcquisition

    X = _log_spaced(150, 1)
    X[:, 2] = np.rint(X[:, 2] * 3) * 10 + 7  # labels 7, 17, 27, 37
    opt = Optimizer(model=_categorical_model())
    camp = Campaign(X, optimizer=opt, categorical=[2])
    assert camp.cat.tolist() == [False, False, True] and camp.log_columns == [0]
    index = [int(i) for i in camp.ask(3)]
    y = [0.3, -0.2, 0.8]
    for i, v in zip(index, y):
        camp.tell(i, v)
    (expected,) = camp.ask()
    acq = ICEEAcquisition(opt, X, index, y, categorical=[2])
    free = np.setdiff1d(np.arange(len(X)), index)
    x, _ = optimize_acqf_discrete(acq, q=1, choices=torch.as_tensor(X[free]))
    assert np.allclose(x.numpy()[0], X[expected])
    with pytest.raises(InputError, match="not among its levels"):
        acq(torch.as_tensor(np.array([[[1e-3, 0.5, 8.0]]])))


def test_encoder_rows_match_the_candidates_unit_cube():
    X = _log_spaced(50, 2)
    enc = CandidateEncoder(X)
    assert np.array_equal(enc.encode_rows(X), enc.unit)


@pytest.mark.parametrize("proposer, attr, value", [(GPUCB(beta=3.5), "beta", 3.5),
                                                     (GPThompson(max_joint=64), "max_joint", 64)])
def test_saved_baselines_come_back_with_their_settings(tmp_path, proposer, attr, value):
    camp = Campaign(np.random.default_rng(0).random((30, 2)), optimizer=proposer)
    camp.save(tmp_path / "c.json")
    back = Campaign.load(tmp_path / "c.json")
    assert type(back.optimizer) is type(proposer) and getattr(back.optimizer, attr) == value


def test_saved_icee_settings_are_every_constructor_parameter(tmp_path):
    opt = Optimizer(mode="sample", batch="fantasy", chunk=1000, threads=1, acquisition="pi")
    s = registry.settings_of(opt)
    assert set(s["params"]) == set(inspect.signature(Optimizer.__init__).parameters) - {"self"}
    camp = Campaign(np.random.default_rng(0).random((30, 2)), optimizer=opt)
    camp.save(tmp_path / "c.json")
    back = Campaign.load(tmp_path / "c.json").optimizer
    assert (back.mode, back.batch, back.chunk, back.threads, back.acquisition) == ("sample", "fantasy", 1000, 1, "pi")


def test_files_without_params_still_load(tmp_path):
    camp = Campaign(np.random.default_rng(0).random((30, 2)), optimizer=Optimizer(mode="sample"))
    camp.save(tmp_path / "c.json")
    data = json.loads((tmp_path / "c.json").read_text())
    s = data["settings"]["optimizer"]
    s.update(s.pop("params"), model_path=None)  # the settings of files written before "params"
    (tmp_path / "old.json").write_text(json.dumps(data))
    assert Campaign.load(tmp_path / "old.json").optimizer.mode == "sample"


def test_unregistered_proposers_need_optimizer_on_load(tmp_path):
    class Mine(RandomSearch):
        name = "mine"

    camp = Campaign(np.random.default_rng(0).random((30, 2)), optimizer=Mine())
    camp.save(tmp_path / "c.json")
    with pytest.raises(CampaignFileError, match="pass optimizer="):
        Campaign.load(tmp_path / "c.json")
    assert Campaign.load(tmp_path / "c.json", optimizer=Mine()).n == 30


def test_the_benchmark_tables_are_the_registry():
    from icee_bo.benchmarks import report, runner

    assert runner.METHODS == tuple(registry.METHODS)
    assert set(report.METHOD_COLORS) <= set(registry.METHODS)
    assert runner.make_method("gp-ucb").beta == 2.0 and runner.make_method("icee-greedy-fast").shortlist == "auto"
    with pytest.raises(InputError, match="gp-prior task"):
        runner.make_method("oracle-ei")
