"""The notebooks run top to bottom (short horizon) and print finite, physically ordered results."""

import pathlib

import nbclient
import nbformat
import pytest

NOTEBOOKS = pathlib.Path(__file__).resolve().parent.parent / "notebooks"


@pytest.mark.slow
def test_rotation_modulation_notebook_runs(monkeypatch):
    monkeypatch.setenv("ROTOPT_NOTEBOOK_HOURS", "2")
    nb = nbformat.read(NOTEBOOKS / "01_rotation_modulation.ipynb", as_version=4)
    nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    ).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    final = {line.split()[0]: float(line.split()[1]) for line in text.splitlines() if line.endswith("nmi)")}
    assert set(final) == {"none", "1axis-4pos", "2axis-16pos", "2axis-5min"}
    assert final["2axis-16pos"] < final["none"]
