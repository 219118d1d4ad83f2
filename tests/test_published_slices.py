"""The committed full-run results against a fresh run of a small slice of them (issue 23, item 8).

The notebooks and benchmarks that produce the published numbers take minutes to hours and are not
re-run in CI; these tests re-run a cheap slice so that the committed numbers cannot silently drift
from what the code computes:

* ``benchmarks/milp_vs_sa.json`` (docs/sa.md, Figs. 8–9; the default marker model): room 1, ArUco
  range 4.4 m, M = 1..3 — the certified slot optimum, its bound, greedy's coverage (exact), and the
  recorded slot, default and SA layouts re-evaluated to their recorded coverages;
* ``docs/img/layout_room1.json`` / ``layout_room2.json`` (the layouts flown in docs/studies/paper_filter.md
  and the first column of the table in docs/fine_coverage.md): the recorded markers re-evaluated
  give the recorded coverage and weights, and the docs print those numbers; room 1's greedy layout
  for M = 10 gives the 78.97 % the docs compare it with.

Mutations these catch: any change of the visibility rules, the pose grid, the weights or the slot
spacing that moves a published coverage (e.g. ``slot_spacing_m`` 0.05 → 0.06 in models/room1.toml,
or the triangle range model read as a disc), a MILP that stops at a non-optimal slot layout, and a
docs table edited by hand away from its JSON.

The MILP's default may polish its layout off the slots (coverage ≥ the slot optimum); the JSON
records the slot optimum, so the MILP runs with ``polish=False``.

The milp_vs_sa slice is under the default marker model, as that notebook now runs. The layouts of
the localisation study were published under the paper's point model (a marker is its centre, hung
exactly: ``mo.paper_model``, docs/marker_model.md) — the model the notebook that made them loads —
so those scenarios are loaded with ``mo.paper_model``.
"""
from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import pytest

import markeropt as mo

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def milp_vs_sa():
    return json.loads((ROOT / "benchmarks/milp_vs_sa.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def room1_aruco():
    sc = mo.load_scenario(ROOT / "models/room1.toml")  # the default marker model, as the notebook loads it
    return replace(sc, camera=replace(sc.camera, range_m=4.4))  # as the notebook builds it


def _row(data, room, rng, M):
    rows = [r for r in data["results"] if r["room"] == room and r["range"] == rng and r["M"] == M]
    assert len(rows) == 1, (room, rng, M)
    return rows[0]


def _layout(sc, markers):
    return [(mo.site_of(sc).faces.index(m["wall"], m["face"]), m["offset_m"]) for m in markers]


def _milp_kwargs():
    from markeropt.placement.options import PATHS

    return {"polish": False} if "polish" in PATHS["milp"][1] else {}


@pytest.mark.parametrize("M", [1, 2, 3])
def test_milp_vs_sa_room1_aruco_slice(milp_vs_sa, room1_aruco, M):
    sc = room1_aruco
    rec = _row(milp_vs_sa, "room1", "ArUco 4.4 m", M)
    assert rec["status"] == "optimal"
    res = mo.solve_placement(sc, M, threads=1, **_milp_kwargs())
    assert res.status == "optimal"
    # exact: the same slots, the same poses, the same integer weights → the same float
    assert res.coverage == pytest.approx(rec["milp"], abs=1e-12)
    assert res.bound == pytest.approx(rec["bound"], abs=1e-12)
    assert mo.solve_placement(sc, M, method="greedy").coverage == pytest.approx(rec["greedy"], abs=1e-12)
    # the published layouts reach the published numbers, and the default's stays under its bound
    assert mo.evaluate_coverage(sc, _layout(sc, rec["milp_markers"])) == pytest.approx(rec["milp"], abs=1e-12)
    assert mo.evaluate_coverage(sc, _layout(sc, rec["sa_markers"])) == pytest.approx(rec["sa"], abs=1e-12)
    assert mo.evaluate_coverage(sc, _layout(sc, rec["default_markers"])) == pytest.approx(rec["default"], abs=1e-12)
    assert rec["milp"] <= rec["default"] <= rec["cbound"] + 1e-12


@pytest.mark.parametrize("room, pct", [("room1", "79.59"), ("room2", "72.44")])
def test_published_layouts_reevaluate_to_their_coverage(room, pct):
    rec = json.loads((ROOT / f"docs/img/layout_{room}.json").read_text(encoding="utf-8"))
    sc = mo.paper_model(mo.load_scenario(ROOT / f"models/{room}.toml"))  # as benchmarks/localization.ipynb solved it
    ev = mo.evaluate_coverage(sc, _layout(sc, rec["markers"]), detail=True)
    assert len(rec["markers"]) == rec["M"]
    assert ev.covered_weight == rec["covered_weight"] and ev.total_weight == rec["total_weight"]
    assert ev.coverage == pytest.approx(rec["coverage"], abs=1e-12)
    assert rec["coverage"] <= rec["bound"] + 1e-12
    assert f"{100 * rec['coverage']:.2f}" == pct
    # the docs print this number (the localization study's layouts, the fine-coverage table)
    text = (ROOT / "docs/studies/paper_filter.md").read_text(encoding="utf-8")
    assert f"{pct} %" in text or f"{pct} vs" in text or f"{pct}," in text
    if room == "room1":
        table = (ROOT / "docs/fine_coverage.md").read_text(encoding="utf-8")
        row = re.search(r"^\| room1 \| 10 \| (\w+) \| ([\d.]+) % \((\d+)\)", table, re.M)
        assert row and row.groups() == (rec["status"], pct, str(int(rec["total_weight"])))  # poses, all of weight 1


def test_room1_greedy_layout_for_ten_markers_is_the_published_one():
    """docs/studies/paper_filter.md compares the MILP layout with greedy's: 79.59 vs 78.97 %;
    docs/placement.md prints greedy's 78.969 %: both under the paper's point model."""
    sc = mo.paper_model(mo.load_scenario(ROOT / "models/room1.toml"))
    g = mo.solve_placement(sc, 10, method="greedy")
    assert f"{100 * g.coverage:.2f}" == "78.97" and f"{100 * g.coverage:.3f}" == "78.969"
    assert "79.59 vs 78.97 %" in (ROOT / "docs/studies/paper_filter.md").read_text(encoding="utf-8")
    assert "| room1 | 10 | 78.969 |" in (ROOT / "docs/placement.md").read_text(encoding="utf-8")
