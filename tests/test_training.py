import dataclasses
import json
import os
import socket
import subprocess
import sys
import tomllib
import warnings

import pytest
import torch

from icee_bo import data, training
from icee_bo.checkpoints import CheckpointError, load_model, save_model
from icee_bo.config import TrainConfig, config_from_dict, dump_config, load_config
from icee_bo.model import ICEEModel, ModelConfig
from icee_bo.priors import GPPriorConfig

TINY = TrainConfig(
    prior=GPPriorConfig(d_min=1, d_max=2),
    model=ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1),
    steps=40, batch_size=8, prefixes=2, queries=32, n_range=(48, 64), t_max=12,
    lr=3e-3, warmup=5, val_every=1000, val_tasks=4, val_n=32, val_budget=5, checkpoint_every_s=1e9,
)


def _losses(folder):
    recs = [json.loads(line) for line in open(os.path.join(folder, "metrics.jsonl"))]
    return [r["loss"] for r in recs if "lr" in r]  # training-step records (not the validation of an interruption)


def test_config_round_trip(tmp_path):
    cfg = dataclasses.replace(TINY, objective="sparse", weighting="none",
                              model=dataclasses.replace(TINY.model, score_rule="logit"))
    assert config_from_dict(TrainConfig, tomllib.loads(dump_config(cfg))) == cfg
    p = tmp_path / "c.toml"
    p.write_text(dump_config(TINY))
    assert load_config(p) == TINY


def test_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"model\.widht"):
        config_from_dict(TrainConfig, {"model": {"widht": 3}})
    with pytest.raises(ValueError, match="noise_prob"):
        config_from_dict(TrainConfig, {"prior": {"noise_prob": 2.0}})
    with pytest.raises(ValueError, match="steps"):
        config_from_dict(TrainConfig, {"steps": 0})


def test_batch_is_deterministic_in_seed_and_step():
    a, b = data.make_batch(TINY, 7), data.make_batch(TINY, 7)
    assert torch.equal(a.xh, b.xh) and torch.equal(a.target, b.target)
    assert not torch.equal(data.make_batch(TINY, 8).xq, a.xq)


def _held_out_loss(model, cfg):
    with torch.no_grad():
        return sum(float(training.batch_loss(model, data.make_batch(cfg, 10**6 + i), cfg, cfg.batch_size * cfg.prefixes))
                   for i in range(8)) / 8


def test_tiny_training_lowers_loss(tmp_path):
    cfg = dataclasses.replace(TINY, steps=150)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        init = ICEEModel(cfg.model)  # the same initialisation train() starts from
    training.train(cfg, tmp_path, progress=False)
    before, after = _held_out_loss(init, cfg), _held_out_loss(load_model(tmp_path), cfg)
    assert after < 0.85 * before, (before, after)


def test_sparse_objective_trains(tmp_path):
    cfg = dataclasses.replace(TINY, objective="sparse", steps=50,
                              model=dataclasses.replace(TINY.model, score_rule="logit"))
    out = training.train(cfg, tmp_path, progress=False)
    assert out["steps"] == 50 and torch.isfinite(torch.tensor(out["loss"]))


def test_resume_gives_the_same_result(tmp_path):
    training.train(TINY, tmp_path / "full", progress=False)
    training.train(TINY, tmp_path / "resumed", progress=False, stop_after=20)
    training.train(TINY, tmp_path / "resumed", resume=True, progress=False)
    a, b = load_model(tmp_path / "full"), load_model(tmp_path / "resumed")
    for (k, v), (_, w) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.allclose(v, w, atol=1e-6), k
    assert _losses(tmp_path / "full") == pytest.approx(_losses(tmp_path / "resumed"), abs=1e-6)


def test_non_finite_loss_stops_and_keeps_checkpoint(tmp_path, monkeypatch):
    training.train(dataclasses.replace(TINY, steps=10), tmp_path, progress=False)
    before = (tmp_path / "model.safetensors").read_bytes()
    real = training.batch_loss

    def bad(model, batch, cfg, denom, **kw):
        return real(model, batch, cfg, denom, **kw) * float("nan")

    monkeypatch.setattr(training, "batch_loss", bad)
    with pytest.raises(training.TrainingError, match="step 10"), pytest.warns(RuntimeWarning, match="steps: 10 -> 20"):
        training.train(dataclasses.replace(TINY, steps=20), tmp_path, resume=True, progress=False)
    assert (tmp_path / "model.safetensors").read_bytes() == before


def test_checkpoint_round_trip_and_version_error(tmp_path):
    m = ICEEModel(TINY.model)
    save_model(tmp_path, m)
    m2 = load_model(tmp_path)
    assert all(torch.equal(a, b) for a, b in zip(m.state_dict().values(), m2.state_dict().values()))
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["format_version"] = 99
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="format_version=99"):
        load_model(tmp_path)
    with pytest.raises(CheckpointError, match="not an icee-bo checkpoint"):
        load_model(tmp_path / "nowhere")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_process_gloo_ddp_matches_single_process(tmp_path):
    cfg = dataclasses.replace(TINY, steps=6)
    (tmp_path / "c.toml").write_text(dump_config(cfg))
    training.train(cfg, tmp_path / "single", progress=False)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", "-m", "icee_bo", "train", "--config", str(tmp_path / "c.toml"),
           "--out", str(tmp_path / "ddp"), "--no-progress"]
    subprocess.run(cmd, check=True, env=env, timeout=240, capture_output=True)
    a, b = load_model(tmp_path / "single"), load_model(tmp_path / "ddp")
    for (k, v), (_, w) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.allclose(v, w, atol=1e-5), k


def test_bf16_on_a_cpu_without_native_bf16_warns_that_it_is_slow(tmp_path, monkeypatch):
    # AMD's AVX2 parts emulate bf16: a --bf16 run there trained 4x slower than fp32 with no word said
    info = tmp_path / "cpuinfo"
    info.write_text("flags\t\t: fpu avx avx2 avx512f\n")
    assert not training.cpu_has_native_bf16(str(info))
    info.write_text("flags\t\t: fpu avx2 avx512_bf16 amx_tile\n")
    assert training.cpu_has_native_bf16(str(info))
    assert training.cpu_has_native_bf16(str(tmp_path / "absent"))  # not Linux: nothing to go on, no warning
    monkeypatch.setattr(training, "cpu_has_native_bf16", lambda: False)
    cfg = dataclasses.replace(TINY, steps=5)
    with pytest.warns(UserWarning, match="without AMX or AVX-512 BF16"):
        training.train(cfg, tmp_path / "run", progress=False, bf16=True)


def test_bf16_training_lowers_loss_and_keeps_the_attention_in_fp32(tmp_path):
    cfg = dataclasses.replace(TINY, steps=150)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        init = ICEEModel(cfg.model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a CPU without native bf16 warns (the next test)
        training.train(cfg, tmp_path, progress=False, bf16=True)
    assert _held_out_loss(load_model(tmp_path), cfg) < 0.85 * _held_out_loss(init, cfg)
    # under the autocast the linear layers run in bf16 but the distance bias and softmax in fp32: with
    # sharp kernels (logits of hundreds) the loss moves by 3e-4 of itself; with them in bf16, by 4e-3
    b = data.make_batch(cfg, 5)
    for blk in [*init.hist_blocks, *init.cand_blocks]:
        blk.attn.raw_scale.data.fill_(200.0)  # sharp kernels: logits of hundreds
    with torch.no_grad():
        fp32 = float(training.batch_loss(init, b, cfg, 16))
        with torch.autocast("cpu", dtype=torch.bfloat16):
            bf16 = float(training.batch_loss(init, b, cfg, 16))
    assert abs(bf16 - fp32) < 1e-3 * abs(fp32), (fp32, bf16)
