"""docs/examples/impactobs_python.ipynb runs top to bottom (nbclient, the
venv's ipykernel) and draws its figures, so the example cannot rot."""

import base64

import nbformat
from nbclient import NotebookClient

from pyharness import REPO, io  # noqa: F401 (fixtures)

NOTEBOOK = REPO / "docs" / "examples" / "impactobs_python.ipynb"


def test_notebook_executes_and_draws_its_figures(io, tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    pngs = [o["data"]["image/png"] for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if o.get("output_type") == "display_data" and "image/png" in o.get("data", {})]
    assert len(pngs) == 3, f"{len(pngs)} figures"
    assert all(base64.b64decode(p)[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "tanwani-full" in text and "e_u_rel" in text
