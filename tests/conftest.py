import numpy as np
import pytest
import torch

from icee_bo.model import ICEEModel, ModelConfig


@pytest.fixture
def tiny_model() -> ICEEModel:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return ICEEModel(ModelConfig(width=32, heads=2, history_layers=1, candidate_layers=1)).eval()


@pytest.fixture
def grid2d() -> np.ndarray:
    return np.random.default_rng(0).random((200, 2))


@pytest.fixture
def benchmark_script():
    """``load(name)``: the module ``benchmarks/<name>.py`` (the scripts are not a package)."""
    import importlib.util
    from pathlib import Path

    def load(name: str):
        path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    return load
