"""Every scenario in models/ loads (``markeropt info``), within the size limits that keep it quick."""
from __future__ import annotations

import json
from pathlib import Path

import markeropt as mo
import pytest

from markeropt import load_scenario
from markeropt.cli.main import main

MODELS = Path(__file__).resolve().parent.parent / "models"
FILES = sorted(MODELS.rglob("*.toml"))


def test_the_realistic_models_exist():
    names = {p.stem for p in FILES}
    assert {"room1", "room2", "lab_l", "office", "warehouse"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(MODELS)))
def test_model_loads_with_markeropt_info(path, tmp_path, capsys):
    out = tmp_path / "info.json"
    assert main(["-q", "info", str(path), "--json", str(out)]) == 0
    info = json.loads(out.read_text())
    assert info["poses"] <= 30_000 and info["slots"] <= 400
    assert info["slots"] > 0 and info["poses"] > 0


def test_models_between_them_use_every_feature():
    sc = {p.stem: load_scenario(p) for p in FILES if p.parent == MODELS}
    from markeropt.model.geometry import signed_area

    assert signed_area(sc["lab_l"].boundary.points) < 0  # a clockwise outline
    assert sc["lab_l"].camera.range_model == "disc"
    assert sc["office"].camera.max_incidence_deg < 90 and sc["warehouse"].camera.max_incidence_deg < 90
    assert all(sc[m].interest for m in ("lab_l", "office", "warehouse"))
    assert len(sc["office"].thin_walls) >= 8
    assert all(not mo.site_of(sc[m]).walls.mountable.all() for m in ("lab_l", "office", "warehouse"))
    # the clockwise lab's markers still face into the room: every boundary face normal points inside
    lab = sc["lab_l"]
    from markeropt.model.geometry import points_in_polygon

    f = mo.site_of(lab).faces
    nb = len(lab.boundary.points)
    sel = f.wall < nb
    probe = f.start[sel] + 0.5 * f.length[sel, None] * f.direction[sel] + 0.05 * f.normal[sel]
    assert points_in_polygon(probe, lab.boundary.array).all()
