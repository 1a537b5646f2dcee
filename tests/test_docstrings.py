"""The examples in the public docstrings run and give what they show."""

import doctest
import importlib

import pytest

MODULES = ["icee_bo.checkpoints", "icee_bo.optimizer", "icee_bo.core.campaign", "icee_bo.core.minimize", "icee_bo.core.encoding", "icee_bo.baselines.gp",
           "icee_bo.baselines.random_search", "icee_bo.benchmarks.suites", "icee_bo.priors.gp", "icee_bo.priors.table"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0
