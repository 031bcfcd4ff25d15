"""notebooks/tour.ipynb runs from top to bottom (executed with nbclient, as a reader would run it)."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "tour.ipynb"


def test_tour_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    headings = [c.source.splitlines()[0] for c in nb.cells if c.cell_type == "markdown" and c.source.startswith("## ")]
    # the tour's order: model, social map, planned path, learning, export
    assert [h.split(". ", 1)[0] for h in headings[:5]] == ["## 1", "## 2", "## 3", "## 4", "## 5"]
    assert all(c.get("outputs", []) == [] for c in nb.cells if c.cell_type == "code"), "commit the notebook unexecuted"
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "T-RRT: success True" in text and "onnxruntime vs torch" in text
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.get("output_type") == "error"]
    assert not errors
    # every figure shows: the four of torchprox.plotting and the reader's own pyplot one
    images = [c for c in nb.cells if c.cell_type == "code" and any("image/png" in o.get("data", {}) for o in c.outputs)]
    assert len(images) >= 5, [c.source.splitlines()[0] for c in images]
