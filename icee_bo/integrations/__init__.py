"""Adapters to other optimisation frameworks; each needs its own optional extra (``icee_bo.integrations.optuna``)."""
