"""Task priors: distributions over functions on discrete candidate sets."""

from icee_bo.priors.gp import GPPrior, GPPriorConfig, TaskBatch, kernel_matrix, robust_cholesky, sample_gp_tasks
from icee_bo.priors.posterior import exact_expected_improvement, exact_probability_of_improvement, posterior_predictive
from icee_bo.priors.table import TablePrior, load_tables

__all__ = [
    "GPPrior", "GPPriorConfig", "TaskBatch", "exact_expected_improvement", "posterior_predictive", "TablePrior", "exact_probability_of_improvement", "kernel_matrix",
    "load_tables", "robust_cholesky", "sample_gp_tasks",
]
