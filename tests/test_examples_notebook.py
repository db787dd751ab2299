"""examples/workbench_tour.ipynb runs from top to bottom in a fresh kernel, as a user runs it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "workbench_tour.ipynb"


def _outputs(cell, kind: str) -> list:
    return [o for o in cell.outputs if kind in o.get("data", {})]


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def test_the_tour_notebook_breeds_renders_validates_and_serves(tmp_path, monkeypatch):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    root = str(NOTEBOOK.parents[1])
    # The kernel inherits the environment: it imports this checkout.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p))
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, naming the cell, if any cell fails

    def cell(marker: str):
        (found,) = [c for c in nb.cells if c.cell_type == "code" and marker in c.source]
        return found

    by_source = {k: cell(k) for k in ("def show(", "for _ in range(3)", "export_individual", "validate(",
                                      "contour_mesh", "await app.ui.ready", "app.breed()")}
    assert len(_outputs(by_source["def show("], "image/png")) == 1  # generation 0
    assert len(_outputs(by_source["for _ in range(3)"], "image/png")) == 3  # three bred generations
    assert _text(by_source["for _ in range(3)"]).count("chose tiles") == 3
    assert len(_outputs(by_source["export_individual"], "image/png")) == 1  # the DSR render
    validation = _text(by_source["validate("])
    assert "PASS" in validation and "silhouette IoU" in validation
    assert _outputs(by_source["validate("], "image/png")  # the side-by-side figure
    assert _outputs(by_source["contour_mesh"], "image/png")  # the 3-D view (static backend)
    page = "".join(o["data"]["text/html"] for o in _outputs(by_source["await app.ui.ready"], "text/html"))
    assert "<iframe" in page and "http://localhost:" in page
    assert "generation 4 (bred from 3)" in _text(by_source["app.breed()"])
    saved = json.loads((tmp_path / "tour-session" / "session.json").read_text())
    assert len(saved["generations"]) == 5 and saved["current"] == 4
    assert saved["generations"][3]["ranking"] == [0, 3]  # the page's two clicks, 0-based in the file
    assert all(len(g["ranking"]) == 3 for g in saved["generations"][:3])
