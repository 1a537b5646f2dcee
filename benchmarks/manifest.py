"""Write or check the MANIFEST.json of each results version (benchmarks/results/v1, v2, v3).

    python benchmarks/manifest.py            # check every version's MANIFEST.json (exit 1 on a problem)
    python benchmarks/manifest.py --write    # (re)write them from the table below, git and the scripts

A manifest records what made a version's results: the commit that made them (the last one that
wrote results there, and every one that did, found with ``git log`` on the folders), the model's
SHA-256 (its ``weights_sha256``: the SHA-256 of ``model.safetensors`` at the commit named), the
command (the script and, per result, the line of the command that wrote it), the machine, and the
number of runs per folder (so a lost run is caught). The check needs git only for the commit and
model checks and skips those without it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

from icee_bo.benchmarks import read_records
from icee_bo.benchmarks.runner import RUN_FILES

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
INSTALL = 'pip install -c constraints.txt -e ".[benchmarks]"'
MACHINE = {"cpu_cores": 2, "gpu": None,
           "note": "the project's 2-core CPU machine, no GPU (benchmarks/README.md); regret suites ran two runs in "
                   "parallel (--jobs 2, one thread each), the scale studies alone"}
VERSIONS = {
    "v1": {"script": "benchmarks/run_all.sh", "var": "$R",
           "commits": ["0aa2747", "489e03a", "f4ffdcd", "f68c465", "e2aafe2", "29902e3", "bcda45d", "8bfcb7a",
                       "056a6af", "ad52448"],
           "model": {"path": "icee_bo/default_model", "at_commit": "0aa2747",
                     "note": "the first shipped model (not in the tree since 5806a19); v1's runs record no model "
                             "digest, so this is the model shipped while they were made, not checked against them"},
           "made_by": {"training-metrics.jsonl": "icee-bo train --config configs/default.toml (the v1 model's run, "
                                                 "shipped in 0aa2747)"},
           "notes": ["logs-bias/ evaluates its own two models (logs-bias/model-*), not the shipped one"]},
    "v2": {"script": "benchmarks/run_v2.sh", "var": "$V",
           "commits": ["5806a19", "120a634", "49b5e7b", "57b25dc", "5d92c9c", "e95df7a"],
           "model": {"path": "icee_bo/default_model", "at_commit": "5806a19",
                     "note": "the v2 model, now models/v2 (same weights_sha256)"},
           "made_by": {"ablation": "the issue-9 ablation: icee-bo train --config configs/ablation/<run>.toml, "
                                   "bash benchmarks/ablation_bench.sh, python benchmarks/ablation.py "
                                   "(benchmarks/README.md, 'Ablation')",
                       "headline.md": "python benchmarks/headline.py benchmarks/results/v2 > benchmarks/results/v2/headline.md"
                                      " (an earlier headline.py: same numbers, fewer columns)",
                       "invariance.md": "python benchmarks/invariance.py benchmarks/results/v2/gp-prior-d2 "
                                        "benchmarks/results/v2/gp-prior-d2-log benchmarks/results/v2/gp-prior-d2-power"},
           "notes": ["training metrics: models/v2/training-metrics.jsonl"]},
    "v3": {"script": "benchmarks/run_v3.sh", "var": "$V",
           "commits": ["c3c9522", "4c345a3", "c85a702", "3028b7e", "60fea5e", "11f91b7", "b3c81e3", "76c52e3"],
           "model": {"path": "icee_bo/default_model", "at_commit": "c3c9522",
                     "note": "models/v3-main with its first stage distilled (configs/screen/h4-distill.toml); "
                             "models/v3-main alone is the main network before distillation (another weights_sha256)"},
           "made_by": {"ablation": "the first-stage ablation: icee-bo train --config configs/screen/h2-k16.toml and "
                                   "configs/screen/h4-k16.toml (their headers)"},
           "notes": ["training metrics: models/v3-main/training-metrics.jsonl and first-stage-metrics.jsonl"]},
}


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, check=True).stdout.decode().strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _git_bytes(*args: str) -> bytes | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None


def _commands(script: str) -> list[tuple[int, str]]:
    """(first line number, joined text) of every command of a shell script, continuations joined."""
    out, start, buf = [], None, []
    for i, line in enumerate((ROOT / script).read_text().splitlines(), 1):
        if start is None:
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            start = i
        buf.append(line.rstrip("\\").strip())
        if not line.endswith("\\"):
            out.append((start, " ".join(buf)))
            start, buf = None, []
    return out


def command_for(script: str, var: str, name: str) -> dict | None:
    """The command of ``script`` that writes ``<var>/<name>``: the most specific matching path
    (loop variables are wildcards), an output (``--out``, ``>``) before a mere mention."""
    best = None
    for line, text in _commands(script):
        for m in re.finditer(r"(--out |> )?" + re.escape(var) + r"/([A-Za-z0-9_.${}-]+)", text):
            tok = m.group(2).rstrip("/")
            parts = re.split(r"\$\{?[A-Za-z_]+\}?", tok)
            if not re.fullmatch(r"[^/\s]+".join(map(re.escape, parts)), name):
                continue
            key = (m.group(1) is not None, sum(map(len, parts)), -line)
            if best is None or key > best[0]:
                best = (key, {"line": line, "text": text})
    return best[1] if best else None


def _run_counts(folder: Path) -> dict:
    """Records per folder holding runs (runs.jsonl.gz and/or runs.jsonl), by path below ``folder``."""
    parents = sorted({f.parent for f in folder.rglob("runs.jsonl*") if f.name in RUN_FILES})
    return {str(d.relative_to(folder)): len(read_records(d)) for d in parents}


def _model_fields(folder: Path) -> set:
    return {r.get("model") for d in _run_counts(folder) for r in read_records(folder / d)
            if r.get("method", "").startswith("icee")}


def build(version: str) -> dict:
    spec, folder = VERSIONS[version], RESULTS / version
    full = [_git("rev-parse", f"{c}^{{commit}}") for c in spec["commits"]]
    if None in full:
        raise SystemExit("git and the full history are needed to write a manifest")
    m = spec["model"]
    at = _git("rev-parse", f"{m['at_commit']}^{{commit}}")
    sha = hashlib.sha256(_git_bytes("show", f"{at}:{m['path']}/model.safetensors")).hexdigest()
    seen = _model_fields(folder) - {None}
    if seen and seen != {sha}:
        raise SystemExit(f"{version}: the runs name models {seen}, not {sha}")
    entries = {}
    for p in sorted(folder.iterdir()):
        if p.name == "MANIFEST.json":
            continue
        cmd = command_for(spec["script"], spec["var"], p.name)
        if p.name in spec["made_by"]:
            cmd = {"made_by": spec["made_by"][p.name]}
        if cmd is None:
            raise SystemExit(f"{version}/{p.name}: no command in {spec['script']} writes it; add it to made_by")
        entries[p.name] = cmd
    return {"version": version, "commit": full[-1], "commits": full,
            "model": {"sha256": sha, "path": m["path"], "at_commit": at, "note": m["note"]},
            "command": {"run": f"bash {spec['script']}", "script": spec["script"], "install": INSTALL,
                        "entries": entries},
            "machine": MACHINE, "runs": _run_counts(folder), "notes": spec["notes"]}


def check(version: str) -> list[str]:
    """Problems with ``benchmarks/results/<version>/MANIFEST.json`` (empty: valid)."""
    folder = RESULTS / version
    path = folder / "MANIFEST.json"
    if not path.is_file():
        return [f"{version}: no MANIFEST.json"]
    try:
        man = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        return [f"{version}: MANIFEST.json is not JSON ({e})"]
    need = {"version", "commit", "commits", "model", "command", "machine", "runs"}
    if not isinstance(man, dict) or need - set(man):
        return [f"{version}: MANIFEST.json lacks {sorted(need - set(man or {}))}"]
    bad = []
    hexd = lambda s, n: isinstance(s, str) and re.fullmatch(f"[0-9a-f]{{{n}}}", s) is not None
    if man["version"] != version:
        bad.append(f"{version}: version is {man['version']!r}")
    if not all(hexd(c, 40) for c in [man["commit"], *man["commits"]]) or man["commit"] not in man["commits"]:
        bad.append(f"{version}: commit/commits must be full hashes, commit among commits")
    sha = man["model"].get("sha256")
    if not hexd(sha, 64):
        bad.append(f"{version}: model.sha256 is not a SHA-256")
    if man["machine"].get("cpu_cores") != 2 or man["machine"].get("gpu") is not None:
        bad.append(f"{version}: machine is not the 2-core CPU machine without a GPU")
    if _git("rev-parse", "--git-dir") is not None:
        for c in man["commits"]:
            if _git("cat-file", "-e", f"{c}^{{commit}}") is None:
                bad.append(f"{version}: commit {c} is not in this repository")
        blob = _git_bytes("show", f"{man['model'].get('at_commit')}:{man['model'].get('path')}/model.safetensors")
        if blob is not None and hashlib.sha256(blob).hexdigest() != sha:
            bad.append(f"{version}: model.sha256 is not the SHA-256 of {man['model'].get('path')} at its commit")
    if _model_fields(folder) - {None, sha}:
        bad.append(f"{version}: ICEE runs name another model than {sha}")
    if _run_counts(folder) != man["runs"]:
        bad.append(f"{version}: runs per folder {_run_counts(folder)} differ from the manifest's {man['runs']}")
    cmd = man["command"]
    names = {p.name for p in folder.iterdir()} - {"MANIFEST.json"}
    if names != set(cmd.get("entries", {})):
        bad.append(f"{version}: entries {sorted(names ^ set(cmd.get('entries', {})))} are not matched by the manifest")
    script = dict(_commands(cmd["script"])) if (ROOT / cmd.get("script", "-")).is_file() else None
    if script is None:
        bad.append(f"{version}: script {cmd.get('script')!r} not found")
    for name, e in cmd.get("entries", {}).items():
        if script is not None and "line" in e and script.get(e["line"]) != e.get("text"):
            bad.append(f"{version}/{name}: {cmd['script']} line {e['line']} is no longer {e.get('text')!r}")
        elif "line" not in e and not e.get("made_by"):
            bad.append(f"{version}/{name}: neither a script line nor made_by")
    return bad


def versions() -> list[str]:
    return sorted(p.name for p in RESULTS.iterdir() if p.is_dir() and re.fullmatch(r"v\d+", p.name))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="write the manifests (needs git), then check them")
    args = ap.parse_args(argv)
    if args.write:
        for v in VERSIONS:
            (RESULTS / v / "MANIFEST.json").write_text(json.dumps(build(v), indent=1) + "\n")
    bad = [b for v in versions() for b in check(v)]
    print("\n".join(bad) if bad else f"manifests valid: {', '.join(versions())}")
    if bad:
        print("(fix the results or run: python benchmarks/manifest.py --write)")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
