"""The benchmark notebooks run end to end in their quick mode (MARKEROPT_QUICK=1: CI rooms, few M).

Each notebook asserts its own consistency checks (SA's coverage is its layout's evaluated coverage,
no MILP layout above its bound, the sweep agrees with evaluate_coverage); a failing check fails here.
The committed notebooks carry the outputs of a full run; this test executes copies and never writes them.
"""
from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def run(name: str, monkeypatch) -> list[str]:
    monkeypatch.setenv("MARKEROPT_QUICK", "1")
    monkeypatch.setenv("MARKEROPT_WORKERS", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(BENCH / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=110, kernel_name="python3", resources={"metadata": {"path": str(BENCH)}}).execute()
    return [o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "stream"]


@pytest.mark.slow
def test_milp_vs_sa_quick(monkeypatch):
    text = "".join(run("milp_vs_sa.ipynb", monkeypatch))
    assert "quick=True" in text
    assert "MILP certified optimal on 12 of 12 instances" in text
    assert "SA above the slot optimum:" in text and ", below: 0" in text


@pytest.mark.slow
def test_landscape_quick(monkeypatch):
    text = "".join(run("landscape.ipynb", monkeypatch))
    assert "quick=True" in text
    assert "box4x3   ArUco 4.4 m" in text and "lroom" in text
