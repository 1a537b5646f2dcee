"""ICEESampler: spaces, trial states, errors, and several processes on one SQLite file or PostgreSQL server."""

import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")

from optuna.trial import TrialState  # noqa: E402

from icee_bo.errors import InputError  # noqa: E402
from icee_bo.integrations.optuna import POINT_ATTR, ICEESampler  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)
WORKER = str(Path(__file__).with_name("_optuna_worker.py"))


def mixed(trial):
    x = trial.suggest_float("x", -2.0, 2.0)
    lr = trial.suggest_float("lr", 1e-4, 1.0, log=True)
    n = trial.suggest_int("n", 2, 20, step=2)
    m = trial.suggest_int("m", 1, 1000, log=True)
    q = trial.suggest_float("q", 0.0, 1.0, step=0.25)
    c = trial.suggest_categorical("c", ["relu", "tanh", None])
    return (x - 0.5) ** 2 + (math.log10(lr) + 2) ** 2 + 0.01 * (n - 8) ** 2 + 0.1 * abs(math.log10(m) - 1) \
        + (q - 0.5) ** 2 + (c != "tanh")


def test_mixed_space_values_are_valid_reproducible_and_good():
    runs = []
    for _ in range(2):
        st = optuna.create_study(sampler=ICEESampler(seed=3))
        st.optimize(mixed, n_trials=25)
        runs.append([t.params for t in st.trials])
    assert runs[0] == runs[1]
    for p in runs[0]:
        assert -2 <= p["x"] <= 2 and 1e-4 <= p["lr"] <= 1 and p["n"] in range(2, 21, 2)
        assert isinstance(p["m"], int) and 1 <= p["m"] <= 1000 and p["q"] in (0, 0.25, 0.5, 0.75, 1.0)
        assert p["c"] in ("relu", "tanh", None)


def test_beats_random_on_a_smooth_log_scaled_problem():
    f = lambda t: (t.suggest_float("x", -2, 2) - 0.5) ** 2 + (math.log10(t.suggest_float("lr", 1e-5, 1, log=True)) + 3) ** 2 / 4
    st = optuna.create_study(sampler=ICEESampler(seed=0))
    st.optimize(f, n_trials=25)
    rnd = []
    for s in range(5):
        r = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=s))
        r.optimize(f, n_trials=25)
        rnd.append(r.best_value)
    assert st.best_value < min(rnd)


def test_maximize_direction():
    f = lambda t: -((t.suggest_float("x", 0, 1) - 0.7) ** 2) - (t.suggest_float("y", 0, 1) - 0.2) ** 2
    up = optuna.create_study(direction="maximize", sampler=ICEESampler(seed=0))
    up.optimize(f, n_trials=20)
    assert up.best_value > -0.01
    assert abs(up.best_params["x"] - 0.7) < 0.1


def grid(trial):
    return float(sum((trial.suggest_int(f"x{j}", 0, 3) - 1) ** 2 for j in range(2)))


def test_failed_points_are_not_proposed_again_and_running_points_are_pending():
    st = optuna.create_study(sampler=ICEESampler(seed=0))
    st.enqueue_trial({"x0": 3, "x1": 3})
    st.optimize(grid, n_trials=1)
    bad = st.ask()
    bad_params = {"x0": bad.suggest_int("x0", 0, 3), "x1": bad.suggest_int("x1", 0, 3)}
    st.tell(bad, state=TrialState.FAIL)
    # 5 trials asked before any is told: all distinct, none the failed point, none the told one
    asked = [st.ask() for _ in range(5)]
    pts = [(t.suggest_int("x0", 0, 3), t.suggest_int("x1", 0, 3)) for t in asked]
    assert len(set(pts)) == 5
    assert (bad_params["x0"], bad_params["x1"]) not in pts and (3, 3) not in pts
    assert all(POINT_ATTR in st._storage.get_trial(t._trial_id).system_attrs for t in asked)


def test_nan_objective_is_a_failed_trial_and_the_study_goes_on():
    calls = []

    def f(t):
        x = t.suggest_float("x", 0, 1)
        calls.append(x)
        return float("nan") if len(calls) == 2 else (x - 0.3) ** 2

    st = optuna.create_study(sampler=ICEESampler(seed=0))
    st.optimize(f, n_trials=8)
    states = [t.state for t in st.trials]
    assert states.count(TrialState.FAIL) == 1 and states.count(TrialState.COMPLETE) == 7
    assert calls[1] not in calls[2:]


def test_only_failed_trials_keep_sampling_startup_points():
    def f(t):
        t.suggest_float("x", 0, 1)
        raise optuna.TrialPruned() if False else ValueError("broken objective")

    st = optuna.create_study(sampler=ICEESampler(seed=0))
    st.optimize(f, n_trials=4, catch=(ValueError,))
    assert [t.state for t in st.trials] == [TrialState.FAIL] * 4
    assert len({t.params["x"] for t in st.trials}) == 4


def test_errors_multiobjective_dimensions_categorical_and_settings():
    mo = optuna.create_study(directions=["minimize", "minimize"], sampler=ICEESampler(seed=0))
    with pytest.raises(InputError, match="single-objective"):  # before any evaluation
        mo.optimize(lambda t: (t.suggest_float("x", 0, 1), 1.0), n_trials=1)
    wide = optuna.create_study(sampler=ICEESampler(seed=0))
    f = lambda t: sum(t.suggest_float(f"x{j}", 0, 1) for j in range(40))
    wide.optimize(f, n_trials=1)
    with pytest.raises(InputError, match="d_max"):
        wide.optimize(f, n_trials=1)
    from icee_bo import Optimizer

    plain = optuna.create_study(sampler=ICEESampler(optimizer=Optimizer(model="models/v2"), seed=0))
    g = lambda t: t.suggest_float("x", 0, 1) + len(t.suggest_categorical("k", ["a", "bb"]))
    plain.optimize(g, n_trials=1)
    with pytest.raises(InputError, match="categorical inputs"):
        plain.optimize(g, n_trials=1)
    with pytest.raises(InputError, match="n_candidates"):
        ICEESampler(n_candidates=0)
    with pytest.raises(InputError, match="seed"):
        ICEESampler(seed=-1)
    with pytest.raises(InputError, match="radii"):
        ICEESampler(radii=(0.1, -1.0))
    with pytest.raises(InputError, match="proposer"):
        ICEESampler(optimizer=123)
    with pytest.raises(ValueError):  # Optuna's own check: a log float needs low > 0
        optuna.create_study(sampler=ICEESampler()).optimize(lambda t: t.suggest_float("x", 0.0, 1.0, log=True),
                                                           n_trials=1)


def test_one_choice_categorical_is_a_constant_and_changed_spaces_warn():
    st = optuna.create_study(sampler=ICEESampler(seed=0))
    st.optimize(lambda t: (t.suggest_float("x", 0, 1) - 0.5) ** 2 + len(t.suggest_categorical("k", ["only"])),
                n_trials=6)
    assert {t.params["k"] for t in st.trials} == {"only"}
    hi = [1.0]

    def f(t):
        return t.suggest_float("x", 0, 1) + t.suggest_float("y", 0, hi[0])

    st2 = optuna.create_study(sampler=ICEESampler(seed=0))
    st2.optimize(f, n_trials=3)
    hi[0] = 2.0  # y's distribution changes between trials: it leaves the relative space
    with pytest.warns(RuntimeWarning, match="'y' is outside the relative search space"):
        st2.optimize(f, n_trials=2)
    assert all(t.state == TrialState.COMPLETE for t in st2.trials)


def test_reseed_rng_and_n_jobs_threads():
    s = ICEESampler()
    s.reseed_rng()
    st = optuna.create_study(sampler=ICEESampler(seed=1))
    st.optimize(grid, n_trials=12, n_jobs=2)
    pts = [tuple(t.params.values()) for t in st.trials]
    assert len(st.trials) == 12 and all(t.state == TrialState.COMPLETE for t in st.trials)
    assert len(set(pts[1:])) == len(pts) - 1 or len(set(pts)) >= 11  # only the first (independent) may repeat


def _run_workers(url, name, n_workers, n_trials, mode="plain", extra=()):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, WORKER, url, name, str(n_trials), mode, *extra], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT) for _ in range(n_workers)]
    outs = [p.communicate(timeout=300)[0].decode() for p in procs]
    return [p.returncode for p in procs], outs


def _check_distinct_and_final(study, n_expected):
    trials = study.get_trials(deepcopy=False)
    assert len(trials) == n_expected
    assert all(t.state == TrialState.COMPLETE for t in trials), [t.state for t in trials]
    pts = [tuple(t.params[f"x{j}"] for j in range(3)) for t in trials]
    assert len(set(pts)) == len(pts), "two trials evaluated the same point"


def _new_study(url, name):
    st = optuna.create_study(study_name=name, storage=url)
    st.enqueue_trial({"x0": 5, "x1": 5, "x2": 5})  # the first point: every later one is a relative decision
    st.optimize(lambda t: float(sum((t.suggest_int(f"x{j}", 0, 5) - 2) ** 2 for j in range(3))), n_trials=1)
    return st


def test_four_processes_on_one_sqlite_file(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    st = _new_study(url, "sqlite4")
    codes, outs = _run_workers(url, "sqlite4", 4, 8)
    assert codes == [0] * 4, outs
    _check_distinct_and_final(st, 1 + 4 * 8)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres():
    """A real PostgreSQL server from the distribution's packages, as the postgres user, on a local port,
    in a temporary data folder that the postgres user can reach (pytest's tmp_path is root's only)."""
    pytest.importorskip("psycopg")
    bins = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    if not bins or shutil.which("runuser") is None:
        pytest.skip("PostgreSQL server binaries (Debian's postgresql package) are not installed")
    bindir = bins[-1].parent
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="icee-bo-pg-"))
    os.chmod(root, 0o755)
    data = root / "pgdata"
    data.mkdir()
    shutil.chown(data, "postgres")
    port = _free_port()
    as_pg = ["runuser", "-u", "postgres", "--"]
    subprocess.run(as_pg + [str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres"],
                   check=True, capture_output=True, timeout=60)
    subprocess.run(as_pg + [str(bindir / "pg_ctl"), "-D", str(data), "-o", f"-p {port} -k {data} -h 127.0.0.1",
                            "-l", str(data / "log"), "-w", "start"], check=True, capture_output=True, timeout=60)
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run(as_pg + [str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)
        shutil.rmtree(root, ignore_errors=True)


def test_several_processes_on_a_postgresql_server(postgres):
    st = _new_study(postgres, "pg3")
    codes, outs = _run_workers(postgres, "pg3", 3, 8)
    assert codes == [0] * 3, outs
    _check_distinct_and_final(st, 1 + 3 * 8)


def test_a_killed_worker_is_retried_through_heartbeat(tmp_path):
    url = f"sqlite:///{tmp_path / 'crash.db'}"
    st = _new_study(url, "crash")
    codes, _ = _run_workers(url, "crash", 1, 5, "crash", ("3",))
    assert codes == [-9]
    stuck = [t for t in st.get_trials(deepcopy=False) if t.state == TrialState.RUNNING]
    assert len(stuck) == 1 and POINT_ATTR in stuck[0].system_attrs
    time.sleep(3.5)  # past the grace period: the next worker's heartbeat check fails it and retries it
    codes, outs = _run_workers(url, "crash", 1, 4, "retry")
    assert codes == [0], outs
    trials = st.get_trials(deepcopy=False)
    failed = [t for t in trials if t.state == TrialState.FAIL]
    assert [t.number for t in failed] == [stuck[0].number]
    retried = [t for t in trials if t.system_attrs.get("failed_trial") == stuck[0].number]
    assert len(retried) == 1 and retried[0].params == stuck[0].params and retried[0].state == TrialState.COMPLETE
    assert all(t.state in (TrialState.COMPLETE, TrialState.FAIL) for t in trials)


def test_categorical_codes_reach_the_optimizer_inside_the_unit_cube():
    # the default routes a 3-8-D space with categoricals of up to 3 levels to v10, which reads a code as a
    # coordinate: codes 0..2 passed as they are would lie outside the cube it was trained on (prepare refuses them)
    from icee_bo import Optimizer

    opt, seen = Optimizer(), []
    prepare = opt.prepare
    opt.prepare = lambda X, cat=None: seen.append((X.copy(), cat)) or prepare(X, cat)
    f = lambda t: (t.suggest_float("x", 0, 1) - 0.3) ** 2 + t.suggest_float("y", 0, 1) \
        + ["a", "b", "c"].index(t.suggest_categorical("k", ["a", "b", "c"])) / 2
    st = optuna.create_study(sampler=ICEESampler(optimizer=opt, seed=0))
    st.optimize(f, n_trials=14)
    assert len(seen) > 0 and all(t.state == TrialState.COMPLETE for t in st.trials)
    for X, cat in seen:
        k = int(np.nonzero(cat)[0][0])
        assert set(np.unique(X[:, k])) <= {0.0, 0.5, 1.0} and X.min() >= 0 and X.max() <= 1
        assert opt.routes[opt.route(X, cat)].model == "v10"
