"""icee-bo: Bayesian optimisation over discrete candidates with a learned in-context policy (ICEE).

The public names are imported on first use (PEP 562), so ``import icee_bo`` and
``icee-bo --help`` do not import torch.
"""

import importlib

__all__ = ["Optimizer", "Campaign", "OptimizationResult", "EvaluationError", "ICEEModel", "ModelConfig", "load_model",
           "History"]
__version__ = "0.1.0"

_WHERE = {"Campaign": "icee_bo.campaign", "load_model": "icee_bo.checkpoints", "ICEEModel": "icee_bo.model",
          "ModelConfig": "icee_bo.model", "EvaluationError": "icee_bo.errors", "OptimizationResult": "icee_bo.optimizer",
          "Optimizer": "icee_bo.optimizer", "History": "icee_bo.core.proposer"}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'icee_bo' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
