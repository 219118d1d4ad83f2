"""benchmarks/localization.ipynb runs end to end in quick mode (MARKEROPT_QUICK=1) in well under 60 s."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_localization_notebook_runs_in_quick_mode(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("MARKEROPT_QUICK", "1")
    monkeypatch.setenv("MARKEROPT_OUT", str(tmp_path))
    nb = nbformat.read(ROOT / "benchmarks" / "localization.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    doc = json.loads((tmp_path / "localization_quick.json").read_text())
    assert set(doc) == {f"{room}/{mode}" for room in ("room1", "room2") for mode in ("cv", "imu", "imu_implicit")}
    assert doc["room1/imu_implicit"]["settings"]["measurement"] == "implicit"
    for key, d in doc.items():
        assert set(d["layouts"]) == {"given", "random", "even"}
        for s in d["layouts"].values():
            assert s["runs"] == 3 and 0 <= s["blind_fraction"] <= 1 and 0 <= s["lost_fraction"] <= 1
        assert d["placement"]["status"] in {"optimal", "time_limit"}  # reported as it is, never relabelled
    for room in ("room1", "room2"):  # what the IMU changes: fewer flights lose track
        assert doc[f"{room}/imu"]["layouts"]["given"]["lost_fraction"] < doc[f"{room}/cv"]["layouts"]["given"]["lost_fraction"]
    assert (tmp_path / "localization_room1_cv.png").stat().st_size > 10_000
