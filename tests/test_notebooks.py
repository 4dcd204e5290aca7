"""The notebooks run top to bottom (short horizon) and print finite, physically ordered results."""

import pathlib

import nbclient
import nbformat
import numpy as np
import pytest

NOTEBOOKS = pathlib.Path(__file__).resolve().parent.parent / "notebooks"


def _printed(monkeypatch, name: str) -> str:
    """Execute notebook ``name`` on a 1 h horizon; what its code cells printed."""
    monkeypatch.setenv("ROTOPT_NOTEBOOK_HOURS", "1")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    ).execute()
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))


@pytest.mark.slow
def test_rotation_modulation_notebook_runs(monkeypatch):
    text = _printed(monkeypatch, "01_rotation_modulation.ipynb")
    final = {line.split()[0]: float(line.split()[1]) for line in text.splitlines() if line.endswith("nmi)")}
    assert set(final) == {"none", "1axis-4pos", "2axis-16pos", "2axis-5min"}
    assert final["2axis-16pos"] < final["none"]


@pytest.mark.slow
def test_observability_notebook_runs(monkeypatch):
    lines = _printed(monkeypatch, "02_observability.ipynb").splitlines()
    good = {ln.split()[0]: int(ln.split()[2].split("/")[0]) for ln in lines if " good " in ln}
    rank = {ln.split()[0]: ln.split()[2] for ln in lines if " rank " in ln}
    assert set(good) == set(rank) == {"none", "2axis-16pos", "2axis-calib"}
    assert good["none"] < good["2axis-16pos"] <= good["2axis-calib"]
    assert rank["2axis-calib"] == "30/30;" and rank["none"] != "30/30;"


@pytest.mark.slow
def test_design_notebook_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("ROTOPT_NOTEBOOK_ITERATIONS", "2")
    lines = _printed(monkeypatch, "03_design_a_law.ipynb").splitlines()
    final = {
        ln.split()[0]: float(ln.split()[2]) for ln in lines if " excess " in ln and ln.split()[1] == "final"
    }
    assert set(final) == {"this_notebook", "2axis-5min", "2axis-16pos", "2axis-designed-nav"}
    assert all(np.isfinite(v) and v > 0 for v in final.values())
    assert (NOTEBOOKS / "designed_law.json").exists()
    (NOTEBOOKS / "designed_law.json").unlink()
