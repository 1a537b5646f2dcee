"""A worker process for the multi-process ICEESampler tests: python _optuna_worker.py URL STUDY N_TRIALS MODE."""

import os
import sys
import time

import optuna

from icee_bo.integrations.optuna import ICEESampler

LEVELS = 6


def objective(trial):
    x = [trial.suggest_int(f"x{j}", 0, LEVELS - 1) for j in range(3)]
    if MODE == "crash" and trial.number == CRASH_AT:
        os.kill(os.getpid(), 9)  # a worker killed mid-trial: its trial stays RUNNING
    time.sleep(0.05)  # an evaluation that takes a little time, so that workers overlap
    return float(sum((v - 2) ** 2 for v in x))


if __name__ == "__main__":
    url, name, n, MODE = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    CRASH_AT = int(sys.argv[5]) if len(sys.argv) > 5 else -1
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    kw = {}
    if MODE in ("crash", "retry"):
        from optuna.storages import RetryFailedTrialCallback

        kw = {"heartbeat_interval": 1, "grace_period": 3, "failed_trial_callback": RetryFailedTrialCallback(max_retry=1)}
    storage = optuna.storages.RDBStorage(url, **kw)
    study = optuna.load_study(study_name=name, storage=storage, sampler=ICEESampler(n_candidates=256))
    study.optimize(objective, n_trials=n)
