"""The notebooks run top to bottom in a fresh kernel (nbclient), show their figures, and are stored clean."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"

#: notebook -> (figures it must display, text its printed output must contain)
EXPECTED = {
    "quickstart.ipynb": (1, ["input (3, 3, 144, 192)", "output (3, 1, 144, 192)", "invariant angles (deg):"]),
    "place_recognition.ipynb": (2, ["raw    Recall@1", "fused  Recall@1", "100 references, 100 queries"]),
    "training.ipynb": (2, ["grey             held-out Recall@1", "learnable layer  held-out Recall@1", "'cutoff':"]),
}


def _outputs(nb: nbformat.NotebookNode) -> tuple[int, str]:
    figures, text = 0, []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.output_type != "error", f"{out.get('ename')}: {out.get('evalue')}"
            if out.output_type == "stream":
                text.append(out.text)
            elif "image/png" in out.get("data", {}):
                figures += 1
            elif "text/plain" in out.get("data", {}):
                text.append(out.data["text/plain"])
    return figures, "".join(text)


def test_every_notebook_is_covered():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_is_stored_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_notebook_executes(name, tmp_path):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    figures, text = _outputs(nb)
    want_figures, want_text = EXPECTED[name]
    assert figures >= want_figures
    for piece in want_text:
        assert piece in text, piece
