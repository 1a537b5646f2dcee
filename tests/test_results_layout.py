"""The committed results tree: benchmarks/results/<version>/<suite>/, a valid MANIFEST.json per
version, raw runs as runs.jsonl.gz that the runner reads and appends beside (issue 17, item 7)."""

import gzip
import importlib.util
import json
import re
from pathlib import Path

from icee_bo.benchmarks import build_tasks, read_records, run_all
from icee_bo.benchmarks import scoreboard as sb

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
SPECS = build_tasks("gp-prior", dims=(2,), n=64, count=2)


def _manifest_module():
    spec = importlib.util.spec_from_file_location("bench_manifest", ROOT / "benchmarks" / "manifest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_results_root_holds_only_versions_and_the_shared_studies():
    names = {p.name for p in RESULTS.iterdir()}
    loose = {n for n in names if not re.fullmatch(r"v\d+", n)} - {"scoreboard", "optuna", "speed"}
    assert not loose, f"results outside benchmarks/results/<version>/ and the cross-model studies (scoreboard, optuna, speed of the shipped default): {sorted(loose)}"
    assert {"v1", "v2", "v3"} <= names


def test_every_results_version_has_a_valid_manifest():
    mod = _manifest_module()
    versions = mod.versions()
    assert {"v1", "v2", "v3"} <= set(versions)
    problems = [p for v in versions for p in mod.check(v)]
    assert not problems, problems


def test_committed_runs_are_compressed():
    plain = [p for v in ("v1", "v2", "v3") for p in (RESULTS / v).rglob("runs.jsonl")]
    assert not plain, f"store these as runs.jsonl.gz: {plain}"


def test_read_records_reads_gz_then_plain_and_run_all_appends_beside(tmp_path):
    run_all(SPECS, ["random"], [0], 3, tmp_path, progress=False)
    plain = tmp_path / "runs.jsonl"
    (tmp_path / "runs.jsonl.gz").write_bytes(gzip.compress(plain.read_bytes()))
    plain.unlink()
    first = read_records(tmp_path)
    assert len(first) == 2
    recs = run_all(SPECS, ["random"], [0, 1], 3, tmp_path, progress=False)  # seed 0 is in the .gz: skipped
    assert len(recs) == 4 and len(plain.read_text().splitlines()) == 2
    assert read_records(tmp_path)[:2] == first and len(read_records(tmp_path)) == 4


def test_scoreboard_seeds_its_baselines_from_a_compressed_cache(tmp_path):
    recs = [{"method": m, "key": m, "x": 0.1} for m in ("gp-ei", "icee-greedy", "random")]
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "runs.jsonl.gz").write_bytes(gzip.compress("".join(json.dumps(r) + "\n" for r in recs).encode()))
    sb._seed_baselines(str(cache), tmp_path / "new")
    assert [r["method"] for r in read_records(tmp_path / "new")] == ["gp-ei", "random"]


def test_scoreboard_fresh_seeds_run_only_the_model_and_seed_no_baselines(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    run_all(SPECS, ["random"], [0], 3, cache, progress=False)  # a committed baseline of the form's seed
    tiny = sb.ScoreSuite("tiny", "gp-prior", {"dims": (2,), "n": 64, "count": 2}, 3, (0,), (0,), None, str(cache), d=2)
    monkeypatch.setattr(sb, "SCOREBOARD", (tiny,))
    sb.run_scoreboard(tmp_path / "fresh", None, None, suites=["tiny"], peers=(), seeds=[7], log=lambda m: None)
    recs = read_records(tmp_path / "fresh" / "tiny")
    assert sorted((r["method"], r["seed"]) for r in recs) == [("icee-greedy", 7)] * 2  # no peers, no cached seed 0
    sb.run_scoreboard(tmp_path / "form", None, None, suites=["tiny"], peers=("random",), log=lambda m: None)
    assert sorted((r["method"], r["seed"]) for r in read_records(tmp_path / "form" / "tiny")) == \
        [("icee-greedy", 0)] * 2 + [("random", 0)] * 2  # the form's seed, its baseline copied from the cache
