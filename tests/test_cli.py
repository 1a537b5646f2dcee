"""The command line: flags validated before any work, one-line errors, no orphaned workers (issue 13)."""

import os
import signal
import subprocess
import sys
import time

import pytest

from icee_bo.cli import main


@pytest.mark.parametrize("argv,msg", [
    (["bench", "--suite", "gp-prior", "--budget", "0"], "--budget must be at least 1"),
    (["bench", "--suite", "gp-prior", "--tasks", "0"], "--tasks must be at least 1"),
    (["bench", "--suite", "gp-prior", "--n", "5", "--budget", "10"], "exceeds --n 5"),
    (["bench", "--suite", "gp-prior", "--seeds", "1", "1"], "lists a value twice"),
    (["bench", "--suite", "gp-prior", "--methods", "icee-greedy", "nope"], "Unknown method"),
    (["scale", "--repeats", "0"], "--repeats must be at least 1"),
])
def test_bad_flags_fail_before_work(tmp_path, capsys, argv, msg):
    argv = argv + (["--out", str(tmp_path / "o")] if argv[0] == "bench" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "runs.jsonl").exists()


def test_os_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["bench", "--suite", "gp-prior", "--out", str(tmp_path / "file")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["scale", "--out", str(tmp_path), "--ns", "100"]) == 2  # checked before measuring
    assert "is a directory" in capsys.readouterr().err


def test_version_and_defaults_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "icee-bo" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    assert "(default: 50)" in capsys.readouterr().out


def _children(pid):
    out = []
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                with open(f"/proc/{p}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(p))
            except (OSError, IndexError, ValueError):
                pass
    return out


@pytest.mark.slow  # spawns a real 2-worker bench; timing-sensitive under a loaded machine (run with -m slow)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_a_parallel_bench_leaves_no_workers(tmp_path):
    cmd = [sys.executable, "-m", "icee_bo", "bench", "--suite", "gp-prior", "--methods", "gp-ei", "--tasks", "8",
           "--budget", "40", "--jobs", "2", "--out", str(tmp_path / "o"), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    kids = []
    while time.time() < deadline and len(kids) < 2:
        time.sleep(0.5)
        kids = _children(proc.pid)
    assert kids, "the workers never started"
    time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    proc.wait(60)
    time.sleep(1)
    alive = [k for k in kids if os.path.exists(f"/proc/{k}") and open(f"/proc/{k}/stat").read().split()[2] != "Z"]
    assert alive == []


def test_scale_reports_no_growth_exponent_from_one_size_measured_twice():
    # the speed tables measure N = 1,024 twice in one run: a slope fitted to two equal sizes was printed as a
    # growth exponent (-0.36), with numpy's RankWarning as the only hint
    from icee_bo.benchmarks import growth_exponent

    assert growth_exponent([1024, 1024], [0.0073, 0.0071]) is None
    assert growth_exponent([1024], [0.0073]) is None
    assert abs(growth_exponent([100, 200, 400], [1.0, 4.0, 16.0]) - 2.0) < 1e-9
