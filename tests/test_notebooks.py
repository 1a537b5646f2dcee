"""Every notebook runs top to bottom in smoke mode (tiny sizes), so none can rot."""

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_in_smoke_mode(path, monkeypatch, tmp_path):
    monkeypatch.setenv("ICEE_BO_SMOKE", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs, f"{path.name}: outputs must be cleared in git"
    # a last cell that fails on any figure with an empty axis (nothing drawn in it)
    nb.cells.append(nbformat.v4.new_code_cell(
        "import matplotlib.pyplot as _plt\n"
        "for _n in _plt.get_fignums():\n"
        "    for _ax in _plt.figure(_n).axes:\n"
        "        assert _ax.lines or _ax.collections or _ax.images or _ax.patches, f'empty axis in figure {_n}'\n"))
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    for cell in nb.cells:  # no notebook may report a failure and still pass
        for out in cell.get("outputs", []):
            text = out.get("text", "") + "".join(str(v) for v in out.get("data", {}).values() if isinstance(v, str))
            bad = re.search(r"failed(?!=0)|traceback", text, re.I)  # "failed=0" in a repr is fine
            assert not bad, f"{path.name}: {text[:300]}"


def test_notebooks_use_only_the_public_api():
    for path in NOTEBOOKS:
        src = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code")
        assert "icee_bo._" not in src and "def _" not in src, path.name
