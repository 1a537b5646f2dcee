"""Training that is safe to interrupt, resume and misconfigure (issue 13)."""

import dataclasses
import json
import os
import signal

import pytest

from icee_bo import training
from icee_bo.config import TrainConfig, config_from_dict
from icee_bo.data import prior_batches
from icee_bo.errors import ConfigError, InputError, TrainingError
from icee_bo.model import ModelConfig
from test_training import TINY as BASE

# the training tests' tiny run, smaller still (these tests train several times)
TINY = dataclasses.replace(BASE, model=ModelConfig(width=16, heads=2, history_layers=1, candidate_layers=1),
                           steps=30, batch_size=4, queries=16, n_range=(40, 48), t_max=10, warmup=2, val_n=24)


def _steps(folder):
    return [json.loads(line)["step"] for line in open(folder / "metrics.jsonl")]


def _interrupting(at, how):
    base = prior_batches(TINY)

    def source(step):
        if step == at:
            if how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)  # handled after this step
            else:
                raise KeyboardInterrupt
        return base(step)
    return source


@pytest.mark.parametrize("how,done", [("sigterm", 8), ("ctrl-c", 7)])
def test_an_interrupt_writes_a_checkpoint_and_a_validation(tmp_path, how, done):
    out = training.train(TINY, tmp_path, progress=False, source=_interrupting(7, how))
    assert out["interrupted"] and out["steps"] == done
    assert (tmp_path / "best" / "model.safetensors").is_file()
    resumed = training.train(TINY, tmp_path, resume=True, progress=False)
    assert resumed["steps"] == TINY.steps
    steps = [s for s in _steps(tmp_path)]
    assert len(steps) == len(set(steps)) or steps.count(done) <= 2  # no step logged twice but the val row


def test_time_limited_run_leaves_best(tmp_path):
    training.train(dataclasses.replace(TINY, steps=10**5), tmp_path, progress=False, time_limit_s=1.0)
    assert (tmp_path / "best" / "config.json").is_file()


def test_resume_refuses_a_folder_it_cannot_resume(tmp_path):
    training.train(TINY, tmp_path / "run", progress=False, stop_after=3)
    (tmp_path / "run" / "trainer_state.pt").unlink()
    before = (tmp_path / "run" / "model.safetensors").read_bytes()
    with pytest.raises(TrainingError, match="no trainer_state"):
        training.train(TINY, tmp_path / "run", resume=True, progress=False)
    with pytest.raises(TrainingError, match="already holds a model"):
        training.train(TINY, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "model.safetensors").read_bytes() == before


def test_resume_with_a_changed_config_names_the_keys(tmp_path):
    training.train(TINY, tmp_path, progress=False, stop_after=3)
    with pytest.raises(TrainingError, match="lr: 0.003 -> 0.01"):
        training.train(dataclasses.replace(TINY, lr=0.01), tmp_path, resume=True, progress=False)


def test_resume_does_not_duplicate_metric_steps(tmp_path):
    training.train(dataclasses.replace(TINY, steps=60), tmp_path, progress=False, stop_after=50)
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    # as if the process died after logging step 75 but before checkpointing it
    (tmp_path / "metrics.jsonl").write_text("\n".join(lines + ['{"step": 75, "loss": 1.0}']) + "\n")
    training.train(dataclasses.replace(TINY, steps=60), tmp_path, resume=True, progress=False)
    steps = [s for s in _steps(tmp_path)]
    assert 75 not in steps and steps == sorted(steps)


@pytest.mark.parametrize("key,value", [("lr", float("inf")), ("grad_clip", float("nan")), ("val_budget", 300),
                                       ("warmup", 10**6)])
def test_bad_schedules_are_refused_at_load(key, value):
    with pytest.raises(ConfigError, match=key):
        config_from_dict(TrainConfig, {key: value})


def test_cuda_on_a_cpu_build_is_a_one_line_error(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(InputError, match="no usable CUDA"):
        training.train(TINY, tmp_path, device="cuda", progress=False)
