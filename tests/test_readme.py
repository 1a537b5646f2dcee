"""README.md runs as written (issue 17): its code blocks are executed, as the notebooks are.

* Every ```python block runs, in order, in one namespace (a later block may use an earlier
  block's names, as a reader pasting them into one session would).
* Every ```bash block runs with ``bash -e``, each in under a minute, except a block whose line
  before (blank lines aside) is ``<!-- not run in tests: reason -->``: pip installs, runs of
  minutes or hours, and commands with illustrative file names. Those are the only ones skipped,
  each with its reason.
* A block in another language (or none) fails the test, so that no new block goes unchecked.

Where they run: a fresh temporary folder stands in for the repository root. The README's paths
are relative to the root, so ``models/`` and ``configs/`` there are symlinks to the repository's
(read-only inputs), while everything a block writes (``campaign.json``, ``results/``, ``runs/``)
lands in the temporary folder. ``OMP_NUM_THREADS=1`` (the README's advice on shared cores) and
``MPLBACKEND=Agg``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
LINKED = ("models", "configs")  # what the blocks read from the repository root
LANGUAGES = ("python", "bash")
FENCE = re.compile(r"^```\s*(\S*)\s*$")
SKIP = re.compile(r"^<!--\s*not run in tests:\s*(.+?)\s*-->$")
BASH_TIMEOUT_S = 60


@dataclass(frozen=True)
class Block:
    lang: str
    line: int  # of the opening fence, 1-based
    code: str
    skip: str | None  # the reason it is not run, or None


def readme_blocks(text: str) -> list[Block]:
    """The fenced code blocks of ``text``, with the skip reason of a marker just before each."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        assert end is not None, f"README.md:{i + 1}: a code block is never closed"
        prev = next((lines[j].strip() for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        marker = SKIP.match(prev)
        blocks.append(Block(m.group(1), i + 1, "\n".join(lines[i + 1:end]) + "\n",
                            marker.group(1) if marker else None))
        i = end + 1
    return blocks


BLOCKS = readme_blocks(README.read_text())
BASH = [b for b in BLOCKS if b.lang == "bash"]


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """The stand-in for the repository root (see the module docstring)."""
    where = tmp_path_factory.mktemp("readme")
    for name in LINKED:
        (where / name).symlink_to(ROOT / name, target_is_directory=True)
    return where


def test_the_parser_sees_markers_and_languages():
    text = "x\n```python\na = 1\n```\n<!-- not run in tests: slow -->\n\n```bash\nsleep 600\n```\n"
    assert readme_blocks(text) == [Block("python", 2, "a = 1\n", None), Block("bash", 7, "sleep 600\n", "slow")]


def test_every_block_is_python_or_bash():
    other = [f"README.md:{b.line} ({b.lang or 'no language'})" for b in BLOCKS if b.lang not in LANGUAGES]
    assert not other, f"blocks this test cannot run: {other}"


def test_python_blocks_run_in_order(root, monkeypatch):
    monkeypatch.chdir(root)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict = {"__name__": "__readme__"}
    ran = 0
    for b in BLOCKS:
        if b.lang != "python":
            continue
        if b.skip:
            continue  # named in the report by test_skipped_blocks_say_why
        exec(compile(b.code, f"README.md:{b.line}", "exec"), namespace)
        ran += 1
    assert ran, "README.md has no python block that runs"
    import matplotlib.pyplot as plt

    plt.close("all")


def test_skipped_blocks_say_why():
    for b in BLOCKS:
        assert b.skip is None or len(b.skip) > 3, f"README.md:{b.line}: say why the block is not run"


@pytest.mark.parametrize("block", BASH, ids=[f"line{b.line}" for b in BASH])
def test_bash_block_runs(block, root):
    if block.skip:
        pytest.skip(f"README.md:{block.line}: {block.skip}")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    done = subprocess.run(["bash", "-e", "-c", block.code], cwd=root, env=env, capture_output=True, text=True,
                          timeout=BASH_TIMEOUT_S)
    assert done.returncode == 0, f"README.md:{block.line} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
