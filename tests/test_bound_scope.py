"""What a bound covers (issue 19, item 3): ``Placement.bound_scope``, the polished default layout,
"optimal" only over its scope, and the CLI line that says so (docs/exact.md, docs/reference/layout_file.md)."""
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
    assert [scope_of(g, 0.5) for g in ("slots", "exact", "typed slots")] == ["slots"] * 3
    assert scope_of(None, 0.5) is None and scope_of("slots", None) is None


def test_bound_scope_on_every_path():
    sc = _factory.micro(6, 5)  # the 0.5 m slots lose a pose here (tests/test_exact_candidates.py)
    slots = mo.solve_placement(sc, 2)
    assert (slots.guarantee, slots.bound_scope, slots.status) == ("slots", "slots", "optimal")
    exact = mo.solve_placement(sc, 2, candidates="exact")
    assert exact.info["candidates"]["continuous_exact"]
    assert (exact.guarantee, exact.bound_scope, exact.status) == ("continuous", "continuous", "optimal")
    refine = mo.solve_placement(sc, 2, candidates="refine", time_limit=30)
    assert (refine.guarantee, refine.bound_scope) == ("continuous", "continuous")
    for res in (mo.solve_placement(sc, 2, method="sa", seed=1, restarts=1, iterations=200),
                mo.solve_placement(sc, 2, method="greedy")):
        assert res.bound is None and res.guarantee is None and res.bound_scope is None
        assert res.to_dict()["bound_scope"] is None
    # exact candidates with conflicts: optimal over the candidates only, a finite set ("slots" scope)
    sep = _separated()
    ex = mo.solve_placement(sep, 3, candidates="exact")
    assert not ex.info["candidates"]["continuous_exact"]
    assert (ex.guarantee, ex.bound_scope, ex.status) == ("exact", "slots", "optimal")
    assert "optimal over the exact candidates" in str(ex)
    for res in (slots, exact, refine):
        d = json.loads(res.to_json())
        assert d["bound_scope"] == res.bound_scope and d["guarantee"] == res.guarantee


@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_default_is_the_slot_optimum_polished(M):
    sc = _separated()
    res = mo.solve_placement(sc, M)
    plain = mo.solve_placement(sc, M, polish=False)
    assert plain.info.get("slot_coverage") is None and plain.bound_scope == "slots"
    assert res.status == plain.status == "optimal"
    # the slot optimum is what is certified; the default layout covers at least as much
    assert res.info["slot_coverage"] == pytest.approx(plain.coverage, abs=1e-12)
    assert res.info["slot_covered_weight"] == pytest.approx(plain.covered_weight, abs=1e-9)
    assert res.covered_weight >= plain.covered_weight - 1e-9
    assert res.bound == pytest.approx(plain.bound, abs=1e-12) and res.bound_scope == "slots"
    assert res.gap == pytest.approx(plain.gap, abs=1e-12) and res.gap >= 0  # the gap of the slot problem
    assert mo.evaluate_coverage(sc, res.markers) == pytest.approx(res.coverage, abs=1e-12)  # re-evaluated
    assert len(res.markers) == M
    _check_feasible(sc, res.markers)
    # over the slots, the polished layout is at least as good as any slot layout (the bound)
    assert res.coverage >= res.bound - 1e-6 * res.bound - 1e-12


def test_polishing_beats_the_slots_where_they_lose():
    sc = _factory.micro(6, 5)
    res = mo.solve_placement(sc, 1)
    # 0.5 m slots see 4 of 6 poses at best; the best point of the walls sees 5 (exact optimum)
    assert res.info["slot_covered_weight"] == pytest.approx(4.0) and res.covered_weight == pytest.approx(5.0)
    assert res.coverage > res.bound  # above the slot bound: the bound covers the slots only
    assert res.status == "optimal" and res.bound_scope == "slots"
    assert "optimal over the slots" in str(res) and "polished" in str(res)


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
    sc = _factory.micro(6, 5)
    # a slot-certified layout, polished, is optimal over the slots — never a continuous optimum
    slot = mo.solve_placement(sc, 2)
    assert slot.status == "optimal" and slot.bound_scope == "slots" and slot.guarantee == "slots"
    # a continuous "optimal" comes only with a continuous bound that the layout meets
    cases = [mo.solve_placement(sc, M, candidates=c, time_limit=30) for M in (1, 2) for c in ("exact", "refine")]
    cases.append(mo.solve_placement(_separated(), 3, candidates="refine", refine_iterations=1))
    for res in cases:
        if res.status == "optimal" and res.bound_scope == "continuous":
            assert res.bound - res.coverage <= 1e-6 * res.coverage + 1e-12
    one_round = cases[-1]
    assert one_round.bound_scope == "continuous" and one_round.status != "optimal" and one_round.gap > 0


def test_polish_option_is_checked():
    sc = _tiny()
    with pytest.raises(SolverError, match="polish"):
        mo.solve_placement(sc, 2, polish="yes")
    with pytest.raises(SolverError, match="polish"):  # refine always polishes: the option is not its
        mo.solve_placement(sc, 2, candidates="refine", polish=False)
    with pytest.raises(SolverError, match="polish"):
        mo.solve_placement(sc, 2, method="sa", polish=False)


def test_cli_line_states_the_scope(tmp_path, capsys):
    path = tmp_path / "micro.json"
    save_scenario(_factory.micro(6, 5), path)
    out = tmp_path / "layout.json"
    assert main(["-q", "solve", str(path), "-M", "1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "optimal over the slots" in text.splitlines()[0]
    assert "polished along the walls" in text
    data = json.loads(out.read_text())
    assert data["bound_scope"] == "slots" and data["guarantee"] == "slots"
    assert data["coverage"] >= data["info"]["slot_coverage"]
    assert main(["-q", "solve", str(path), "-M", "1", "--method", "greedy"]) == 0
    assert "heuristic (no bound)" in capsys.readouterr().out.splitlines()[0]
