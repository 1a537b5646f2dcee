"""Red-team defects of issue 17 in training, the model, checkpoints, the CLI and the errors.

Each test fails on ebb7607 and passes after its fix.
"""

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import icee_bo.model as model_module
from icee_bo import training
from icee_bo.checkpoints import checkpoint_file, load_model, read_config, save_model
from icee_bo.cli import main
from icee_bo.config import dump_config
from icee_bo.decision import CandidateScorer
from icee_bo.errors import CheckpointError, IceeBoError, InputError
from icee_bo.model import ICEEModel, ModelConfig, history_features
from icee_bo.values import standardize
from test_training_safety import TINY

REPO = Path(__file__).resolve().parents[1]
SHIPPED = [None, REPO / "models" / "v2", REPO / "models" / "v3-main"]  # None: icee_bo.checkpoints.load_model()'s default


# ---- 1. an outlier does not merge the other values' ranks ----------------------------------------------------------

def _old_history_features(y, valid, kind="z"):
    """history_features as it was on ebb7607 (ranks and the best flag from the standardised values)."""
    z64 = standardize(y, valid)[0]
    v = valid.float()
    n = v.sum(1, keepdim=True).clamp_min(1.0)
    zmin = torch.where(valid, z64, math.inf).min(1, keepdim=True).values
    gap = (z64 - zmin).float()
    is_best = (gap <= 0).float()
    z = z64.float()
    logt = torch.log1p(n).expand_as(z) / math.log(101.0)
    if kind == "z":
        return torch.stack([z, gap, is_best, logt], dim=-1) * v.unsqueeze(-1)
    key = torch.where(valid, z64, math.inf)
    less = (key.unsqueeze(2) > key.unsqueeze(1)).to(torch.float64)
    equal = (key.unsqueeze(2) == key.unsqueeze(1)).to(torch.float64)
    rank = (less * valid.unsqueeze(1)).sum(2) + 0.5 * (equal * valid.unsqueeze(1)).sum(2)
    p = (rank / n.to(torch.float64)).clamp(1e-6, 1 - 1e-6)
    score = math.sqrt(2.0) * torch.erfinv(2 * p - 1)
    if kind == "z+rank":
        feats = [z, gap, is_best, logt, score.float()]
    else:
        smin = torch.where(valid, score, math.inf).min(1, keepdim=True).values
        sgap = score - smin
        feats = [score.float(), sgap.float(), (sgap <= 0).float(), logt]
    return torch.stack(feats, dim=-1) * v.unsqueeze(-1)


def _scorer(folder, n=64, seed=0):
    model = load_model(folder)
    x = torch.rand(1, n, 2, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    return CandidateScorer(model, x)


def _scores(scorer, y):
    index = torch.arange(len(y)).view(1, -1)
    return scorer.log_scores(index, torch.tensor([y], dtype=torch.float64))


@pytest.mark.parametrize("kind", ["z", "z+rank", "rank"])
def test_an_outlier_keeps_the_other_values_ranks_and_one_best_flag(kind):
    y = torch.tensor([[0.1, 0.2, 0.3, 1e300]], dtype=torch.float64)
    ordinary = torch.tensor([[0.1, 0.2, 0.3, 0.4]], dtype=torch.float64)
    valid = torch.ones_like(y, dtype=torch.bool)
    out, ref = history_features(y, valid, kind), history_features(ordinary, valid, kind)
    best = 2  # the best flag's column in every kind
    assert out[0, :, best].tolist() == [1.0, 0.0, 0.0, 0.0]
    if kind != "z":  # the rank scores are those of any history in the same order
        rank_cols = [4] if kind == "z+rank" else [0, 1, 2]
        assert torch.equal(out[..., rank_cols], ref[..., rank_cols])


def test_default_model_decides_an_outlier_history_by_its_ranks():
    """The shipped model reads ranks only: a 1e300 penalty is just the worst value."""
    scorer = _scorer(None)
    assert load_model().cfg.value_features == "rank"
    assert torch.equal(_scores(scorer, [0.1, 0.2, 0.3, 1e300]), _scores(scorer, [0.1, 0.2, 0.3, 0.4]))
    assert not torch.equal(_scores(scorer, [0.1, 0.2, 0.3, 1e300]), _scores(scorer, [0.2, 0.2, 0.2, 1e300]))


def test_models_v2_tells_distinct_values_beside_an_outlier_from_ties():
    scorer = _scorer(REPO / "models" / "v2")
    assert load_model(REPO / "models" / "v2").cfg.value_features == "z+rank"
    assert not torch.equal(_scores(scorer, [0.1, 0.2, 0.3, 1e300]), _scores(scorer, [0.2, 0.2, 0.2, 1e300]))


@pytest.mark.parametrize("folder", SHIPPED[:2], ids=["default", "v2"])
def test_ordinary_histories_score_bit_identically_to_before(folder, monkeypatch):
    gen = torch.Generator().manual_seed(3)
    scorer = _scorer(folder, n=128, seed=1)
    histories = [torch.randn(t, generator=gen, dtype=torch.float64) * 10 ** float(e)
                 for t, e in [(1, 0), (5, 0), (12, 3), (30, -4), (60, 8)]]
    histories.append(torch.round(torch.randn(25, generator=gen, dtype=torch.float64)))  # ties
    new = [_scores(scorer, h.tolist()) for h in histories]
    monkeypatch.setattr(model_module, "history_features", _old_history_features)
    old = [_scores(scorer, h.tolist()) for h in histories]
    for a, b in zip(new, old):
        assert torch.equal(a, b)


# ---- 6. interrupts during the end of training -----------------------------------------------------------------------

def _interrupt_at(at):
    from icee_bo.data import prior_batches

    base = prior_batches(TINY)

    def source(step):
        if step == at:
            raise KeyboardInterrupt  # the first Ctrl-C
        return base(step)
    return source


def _ctrl_c_during_validation(monkeypatch, times):
    real = training.validation_auc
    sent = []

    def validation(*a, **k):
        while len(sent) < times:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **k)
    monkeypatch.setattr(training, "validation_auc", validation)


def _consistent(folder):
    """The weights, config and trainer state in ``folder`` belong to one save, and best/ (if any)
    loads; returns the step."""
    load_model(folder)
    if (folder / "best").exists():
        load_model(folder / "best")
    state = torch.load(checkpoint_file(folder, training.TRAINER_STATE), weights_only=True)
    assert read_config(folder)["extra"]["step"] == state["step"]
    return state["step"]


def _train_to_the_end(folder):
    try:
        return training.train(TINY, folder, progress=False, source=_interrupt_at(7))
    except KeyboardInterrupt:  # not raised out of pytest, which would end the session
        pytest.fail("a Ctrl-C during the final validation escaped train()")


def test_a_second_ctrl_c_during_the_final_validation_keeps_checkpoint_and_best(tmp_path, monkeypatch, capsys):
    _ctrl_c_during_validation(monkeypatch, times=1)
    out = _train_to_the_end(tmp_path)
    assert out["interrupted"] and out["steps"] == 7
    assert _consistent(tmp_path) == 7
    load_model(tmp_path / "best")
    assert "final validation" in capsys.readouterr().err
    assert training.train(TINY, tmp_path, resume=True, progress=False)["steps"] == TINY.steps


def test_a_third_ctrl_c_skips_the_final_validation_but_not_the_checkpoint(tmp_path, monkeypatch, capsys):
    _ctrl_c_during_validation(monkeypatch, times=2)
    out = _train_to_the_end(tmp_path)
    assert out["interrupted"] and out["steps"] == 7 and out["best_val_auc"] is None
    assert _consistent(tmp_path) == 7
    assert "skipped" in capsys.readouterr().err
    assert training.train(TINY, tmp_path, resume=True, progress=False)["steps"] == TINY.steps


class _Killed(BaseException):
    """Stands in for kill -9: nothing catches it."""


@pytest.mark.parametrize("at", range(1, 9))
def test_a_kill_anywhere_in_a_save_leaves_a_loadable_resumable_run(tmp_path, monkeypatch, at):
    training.train(TINY, tmp_path, progress=False, stop_after=3)
    real, calls = os.replace, []

    def replace(*a, **k):
        calls.append(a)
        if len(calls) == at:
            raise _Killed
        return real(*a, **k)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(_Killed):
        training.train(TINY, tmp_path, resume=True, progress=False, stop_after=6)
    monkeypatch.setattr(os, "replace", real)
    assert _consistent(tmp_path) in (3, 6)
    assert training.train(TINY, tmp_path, resume=True, progress=False)["steps"] == TINY.steps
    assert _consistent(tmp_path) == TINY.steps


def test_the_checkpoint_is_written_before_the_final_validation(tmp_path, monkeypatch):
    def validation(*a, **k):
        assert _consistent(tmp_path) == TINY.steps
        raise _Killed
    monkeypatch.setattr(training, "validation_auc", validation)
    with pytest.raises(_Killed):
        training.train(TINY, tmp_path, progress=False)
    assert _consistent(tmp_path) == TINY.steps


def test_the_final_validation_is_announced(tmp_path, capsys):
    training.train(TINY, tmp_path, progress=False, stop_after=4)
    assert "final validation" in capsys.readouterr().err


def test_validation_auc_leaves_the_mode_it_found():
    model = ICEEModel(TINY.model)
    for mode in (False, True):
        model.train(mode)
        training.validation_auc(model, TINY)
        assert model.training is mode


# ---- 8. an edited checkpoint config -----------------------------------------------------------------------------

def test_an_edited_checkpoint_config_is_refused(tmp_path):
    save_model(tmp_path, ICEEModel(ModelConfig(width=16, heads=2, history_layers=1, candidate_layers=1)))
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["model"]["value_features"] = "rank"
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="config_sha256"):
        load_model(tmp_path)


def test_a_checkpoint_without_a_config_digest_still_loads(tmp_path):
    save_model(tmp_path, ICEEModel(ModelConfig(width=16, heads=2, history_layers=1, candidate_layers=1)))
    cfg = json.loads((tmp_path / "config.json").read_text())
    del cfg["config_sha256"]
    cfg["model"]["value_features"] = "rank"  # unverifiable, as every checkpoint saved before the digest
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    assert load_model(tmp_path).cfg.value_features == "rank"


@pytest.mark.parametrize("folder", SHIPPED, ids=["default", "v2", "v3-main"])
def test_shipped_checkpoints_carry_and_pass_a_config_digest(folder):
    from icee_bo.checkpoints import default_model_path

    assert "config_sha256" in read_config(folder or default_model_path())
    load_model(folder)


# ---- 10. the train command ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("minutes", ["0", "-1", "nan"])
def test_nonpositive_minutes_are_refused_before_work(tmp_path, capsys, minutes):
    (tmp_path / "c.toml").write_text(dump_config(TINY))
    assert main(["train", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "run"), "--no-progress",
                 "--minutes", minutes]) == 2
    assert "--minutes" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    with pytest.raises(InputError, match="time_limit_s"):
        training.train(TINY, tmp_path / "run", time_limit_s=0)


def test_a_finished_run_resumed_reports_its_last_loss(tmp_path):
    first = training.train(TINY, tmp_path, progress=False)
    again = training.train(TINY, tmp_path, resume=True, progress=False)
    assert again["steps"] == TINY.steps and again["loss"] == first["loss"] and math.isfinite(again["loss"])
    assert again["best_val_auc"] == first["best_val_auc"]


def test_ddp_prints_one_summary_without_inf(tmp_path):
    from test_training import _free_port

    cfg = dataclasses.replace(TINY, steps=4)
    (tmp_path / "c.toml").write_text(dump_config(cfg))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", "-m", "icee_bo", "train", "--config", str(tmp_path / "c.toml"),
           "--out", str(tmp_path / "ddp"), "--no-progress"]
    run = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=240, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    summaries = [line for line in run.stdout.splitlines() if "best_val_auc=" in line]
    assert len(summaries) == 1 and "inf" not in summaries[0], run.stdout


# ---- README: the errors and a quick --help --------------------------------------------------------------------------

def test_loop_errors_live_in_icee_bo_errors():
    from icee_bo.errors import CallbackError, EvaluationError, LoopError, OptimizationInterrupted

    assert issubclass(EvaluationError, LoopError) and issubclass(CallbackError, LoopError)
    assert issubclass(OptimizationInterrupted, IceeBoError) and issubclass(OptimizationInterrupted, KeyboardInterrupt)
    assert not issubclass(OptimizationInterrupted, Exception)  # except Exception must not swallow a Ctrl-C
    assert issubclass(InputError, Exception) and issubclass(EvaluationError, RuntimeError)
    assert OptimizationInterrupted("stopped", result=[1]).result == [1]


def test_the_old_import_locations_are_the_same_classes():
    import icee_bo
    import icee_bo.errors
    import icee_bo.optimizer

    for name in ("EvaluationError", "CallbackError", "OptimizationInterrupted"):
        assert getattr(icee_bo.optimizer, name) is getattr(icee_bo.errors, name)
    assert icee_bo.EvaluationError is icee_bo.errors.EvaluationError


def test_help_does_not_import_torch():
    code = """
import contextlib, io, sys
from icee_bo.cli import build_parser
for argv in (["--help"], ["train", "--help"], ["scale", "--help"], ["demo", "--help"], ["bench", "--help"]):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        build_parser().parse_args(argv)
print(sorted(m for m in sys.modules if m == "torch" or m.startswith("icee_bo.")))
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=REPO).stdout
    assert "torch" not in out.split("'"), out


def test_bench_help_still_lists_the_names(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = capsys.readouterr().out
    assert "gp-prior" in text and "icee-greedy" in text and "@" not in text


def test_a_run_written_before_these_changes_resumes(tmp_path):
    """Folders of the previous code (e.g. a long run in progress): no config_sha256, no loss in the trainer state."""
    training.train(TINY, tmp_path, progress=False, stop_after=5)
    cfg = json.loads((tmp_path / "config.json").read_text())
    del cfg["config_sha256"]
    (tmp_path / "config.json").write_text(json.dumps(cfg, indent=2))
    state = torch.load(tmp_path / training.TRAINER_STATE, weights_only=True)
    del state["loss"]
    torch.save(state, tmp_path / training.TRAINER_STATE)
    out = training.train(TINY, tmp_path, resume=True, progress=False)
    assert out["steps"] == TINY.steps and math.isfinite(out["loss"])
    assert "config_sha256" in read_config(tmp_path)
