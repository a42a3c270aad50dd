"""The notebooks stay executable (in their fast configuration)."""

import os
import sys

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "notebooks")


@pytest.mark.slow  # CI time (7+ minutes); what they call is tested in test_inverse.py and test_batch.py
@pytest.mark.parametrize("name", sorted(n for n in os.listdir(ROOT) if n.endswith(".ipynb")))
def test_notebook_runs(name, monkeypatch):
    monkeypatch.setenv("JMPM_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # the kernel spec launches "python": make it this interpreter (CI runs the venv's python without activating it)
    monkeypatch.setenv("PATH", os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    nb = nbformat.read(os.path.join(ROOT, name), as_version=4)
    # execute() raises CellExecutionError on the first failing cell (the notebook's own asserts included)
    nbclient.NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": ROOT}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                   if o.output_type == "stream")
    # it ran to its results
    expect = {"calibrate_k_E.ipynb": ("fitted", "correlation of log k and log E"),
              "batches_k_E.ipynb": ("best start", "d ln s / d ln E", "5-95% band")}[name]
    assert all(e in text for e in expect), text[-2000:]
