"""What a bound covers: ``Placement.bound_scope``, the polished default layout with one bound over
continuous positions (never below the coverage printed), "optimal" only over its scope, and the CLI
line that says so (docs/exact.md, docs/reference/layout_file.md)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import markeropt as mo
from markeropt.candidates.exact import polish_layout
from markeropt.cli.main import main
from markeropt.errors import SolverError
from markeropt.io.scenario_file import save_scenario
from markeropt.placement.result import BOUND_SCOPES, scope_of

import _factory
from _factory import tiny_room


_tiny = tiny_room  # tests/_factory.py


def _separated():
    """Tiny room whose separation binds: slots 0.4 m apart, markers ≥ 0.9 m apart on a face."""
    return _tiny(markers={"slot_spacing_m": 0.4, "min_separation_m": 0.9})


def _check_feasible(sc, markers):
    """Every marker within the edge margin of its face, markers on one face ≥ min_separation apart."""
    site = mo.site_of(sc)
    m, sep = sc.markers.edge_margin_m, sc.markers.min_separation_m
    by_face: dict = {}
    for mk in markers:
        f = site.faces.index(mk.wall, mk.face)
        W = float(site.faces.length[f])
        assert min(m, W / 2) - 1e-9 <= mk.offset_m <= max(W - m, W / 2) + 1e-9
        by_face.setdefault(f, []).append(mk.offset_m)
    for offs in by_face.values():
        offs.sort()
        assert all(b - a >= sep - 1e-9 for a, b in zip(offs, offs[1:]))


def test_scope_is_derived_from_the_guarantee():
    assert set(BOUND_SCOPES) == {"slots", "continuous"}
    assert scope_of("continuous", 0.5) == "continuous"
    assert [scope_of(g, 0.5) for g in ("slots", "exact", "robust cells", "typed slots")] == ["slots"] * 4
    assert scope_of(None, 0.5) is None and scope_of("slots", None) is None


def test_bound_scope_on_every_path():
    sc = _factory.micro(8, 2)  # the 0.5 m slots lose a pose here
    default = mo.solve_placement(sc, 2)
    assert (default.guarantee, default.bound_scope, default.status) == ("continuous", "continuous", "optimal")
    plain = mo.solve_placement(sc, 2, polish=False)
    assert (plain.guarantee, plain.bound_scope, plain.status) == ("slots", "slots", "optimal")
    exact = mo.solve_placement(sc, 2, candidates="exact")
    assert (exact.guarantee, exact.bound_scope, exact.status) == ("continuous", "continuous", "optimal")
    for res in (mo.solve_placement(sc, 2, method="sa", seed=1, restarts=1, iterations=200),
                mo.solve_placement(sc, 2, method="greedy")):
        assert res.bound is None and res.guarantee is None and res.bound_scope is None
        assert res.to_dict()["bound_scope"] is None
    # the robust cells with conflicts, unpolished: optimal over those candidates only ("slots" scope)
    ex = mo.solve_placement(_separated(), 3, candidates="exact", polish=False)
    assert (ex.guarantee, ex.bound_scope, ex.status) == ("robust cells", "slots", "optimal")
    assert "optimal over the robust cells" in str(ex)
    for res in (default, plain, exact, ex):
        d = json.loads(res.to_json())
        assert d["bound_scope"] == res.bound_scope and d["guarantee"] == res.guarantee
        assert res.bound >= res.coverage  # one bound, over a scope that holds the layout printed


@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_default_is_the_slot_optimum_polished_and_bounded_over_continuous_positions(M):
    sc = _separated()
    res = mo.solve_placement(sc, M)
    plain = mo.solve_placement(sc, M, polish=False)
    assert plain.info.get("slot_coverage") is None and plain.bound_scope == "slots"
    assert plain.status == res.info["slot_status"] == "optimal"
    # the slot certificate travels with the polished layout
    assert res.info["slot_coverage"] == pytest.approx(plain.coverage, abs=1e-12)
    assert res.info["slot_covered_weight"] == pytest.approx(plain.covered_weight, abs=1e-9)
    assert res.info["slot_bound"] == pytest.approx(plain.bound, abs=1e-12)
    assert res.covered_weight >= plain.covered_weight - 1e-9
    # the printed bound is over continuous positions, so it is above the slot optimum and the layout
    assert res.bound_scope == "continuous" and res.bound >= res.coverage >= plain.coverage - 1e-12
    assert res.gap == pytest.approx((res.bound - res.coverage) / res.coverage, abs=1e-12)
    assert mo.evaluate_coverage(sc, res.markers) == pytest.approx(res.coverage, abs=1e-12)  # re-evaluated
    assert len(res.markers) == M
    _check_feasible(sc, res.markers)


def test_polishing_beats_the_slots_where_they_lose():
    sc = _factory.micro(8, 2)
    res = mo.solve_placement(sc, 1)
    # 0.5 m slots see 3 of 8 poses at best; the best robust point of the walls sees 4 (the continuous optimum)
    assert res.info["slot_covered_weight"] == pytest.approx(3.0) and res.covered_weight == pytest.approx(4.0)
    assert res.info["slot_bound"] < res.coverage <= res.bound  # past the slot bound, never past its own
    assert res.status == "optimal" and res.bound_scope == "continuous"
    assert "optimal over continuous positions" in str(res) and "polished" in str(res)


@pytest.mark.parametrize("seed", range(6))
def test_polish_never_lowers_coverage_and_keeps_the_rules(seed):
    sc = _separated()
    rng = np.random.default_rng(seed)
    slots = mo.site_of(sc).slots
    conflicts = {tuple(p) for p in slots.conflicts(sc.markers.min_separation_m)}
    pick: list[int] = []
    for s in rng.permutation(len(slots)):
        if all((min(s, t), max(s, t)) not in conflicts for t in pick):
            pick.append(int(s))
        if len(pick) == 4:
            break
    layout = [(int(slots.face[s]), float(slots.offset[s])) for s in pick]
    out = polish_layout(sc, layout)
    assert mo.evaluate_coverage(sc, out) >= mo.evaluate_coverage(sc, layout) - 1e-12
    _check_feasible(sc, out)


def test_optimal_only_over_the_scope():
    # a continuous "optimal" comes only with a continuous bound that the layout meets; an open
    # continuous gap is never "optimal", whatever the slots proved
    cases = [mo.solve_placement(_factory.micro(8, 2), M, candidates=c) for M in (1, 2) for c in ("slots", "exact")]
    for res in cases:
        assert res.bound >= res.coverage
        if res.status == "optimal":
            assert res.bound - res.coverage <= 1e-6 * res.coverage + 1e-12


def test_an_open_continuous_gap_is_not_optimal():
    from markeropt.placement.result import Placement

    res = Placement(markers=(), coverage=0.5, covered_weight=5.0, total_weight=10.0, bound=0.51, gap=0.02,
                    status="time_limit", method="milp", runtime_s=1.0, guarantee="continuous",
                    info={"slot_status": "optimal", "slot_coverage": 0.49, "slot_bound": 0.49})
    assert res.status_line() == "slots certified; continuous gap 2.0000 % (time_limit)"


def test_polish_option_is_checked():
    sc = _tiny()
    with pytest.raises(SolverError, match="polish"):
        mo.solve_placement(sc, 2, polish="yes")
    with pytest.raises(SolverError, match="refine"):  # one continuous path: the default one
        mo.solve_placement(sc, 2, candidates="refine")
    with pytest.raises(SolverError, match="polish"):
        mo.solve_placement(sc, 2, method="sa", polish=False)


def test_cli_line_states_the_scope(tmp_path, capsys):
    path = tmp_path / "micro.json"
    save_scenario(_factory.micro(8, 2), path)
    out = tmp_path / "layout.json"
    assert main(["-q", "solve", str(path), "-M", "1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "optimal over continuous positions" in text.splitlines()[0]
    assert "polished along the walls" in text
    data = json.loads(out.read_text())
    assert data["bound_scope"] == "continuous" and data["guarantee"] == "continuous"
    assert data["bound"] >= data["coverage"] > data["info"]["slot_coverage"]
    assert main(["-q", "solve", str(path), "-M", "1", "--method", "greedy"]) == 0
    assert "heuristic (no bound)" in capsys.readouterr().out.splitlines()[0]
