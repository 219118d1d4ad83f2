"""Certified placement: brute force optima, status discipline, separation, cross-checked formulations."""
from __future__ import annotations

import json

import numpy as np
import pytest

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.cli.main import main
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.highs_model import build_pyomo
from markeropt.formulations.cover_cvxpy import slot_values, solve_cover_cvxpy

from _factory import slot_brute_force, tiny_room


_tiny = tiny_room  # tests/_factory.py


_brute_force = slot_brute_force  # tests/_factory.py


@pytest.mark.parametrize("M", [1, 2, 3])
def test_milp_optimum_equals_brute_force(M):
    sc = _tiny()
    assert len(mo.site_of(sc).slots) <= 60
    res = mo.solve_placement(sc, M)
    assert res.info["slot_status"] == "optimal" and res.bound_scope == "continuous"
    # the slot optimum is certified; the layout returned is it polished along the walls (never less),
    # with a bound over continuous positions (never below it)
    slot = res.info["slot_coverage"]
    assert res.info["slot_covered_weight"] == pytest.approx(_brute_force(sc, M), abs=1e-9)
    assert res.info["slot_bound"] == pytest.approx(slot, rel=1e-6)
    assert res.covered_weight >= res.info["slot_covered_weight"] - 1e-9
    assert res.bound >= res.coverage >= slot - 1e-12
    assert res.success == (res.status == "optimal") and (res.status != "optimal" or res.gap <= 1e-6)
    plain = mo.solve_placement(sc, M, polish=False)
    assert plain.covered_weight == pytest.approx(_brute_force(sc, M), abs=1e-9)
    assert plain.bound - plain.coverage <= 1e-6 * plain.coverage + 1e-12


def test_min_separation_is_respected_and_optimal_under_conflicts():
    sc = _tiny(markers={"slot_spacing_m": 0.4, "min_separation_m": 0.9})
    assert len(mo.site_of(sc).slots.conflicts(0.9)) > 0
    res = mo.solve_placement(sc, 3)
    by_face = {}
    for m in res.markers:
        by_face.setdefault((m.wall, m.face), []).append(m.offset_m)
    for offs in by_face.values():
        offs.sort()
        assert all(b - a >= 0.9 - 1e-9 for a, b in zip(offs, offs[1:]))  # polished markers too
    assert res.info["slot_covered_weight"] == pytest.approx(_brute_force(sc, 3), abs=1e-9)
    assert res.covered_weight >= res.info["slot_covered_weight"] - 1e-9


def test_reported_coverage_is_the_independent_evaluation():
    sc = _tiny(interest=[{"points": [[0, 0], [2, 0], [2, 2], [0, 2]], "weight": 2.5}])
    res = mo.solve_placement(sc, 4)
    assert mo.evaluate_coverage(sc, res.markers) == pytest.approx(res.coverage, abs=1e-12)
    again = mo.solve_placement(sc, 4)
    assert [m.to_dict() for m in again.markers] == [m.to_dict() for m in res.markers]  # deterministic


def test_time_limit_returns_incumbent_with_a_valid_bound():
    sc = mo.load_scenario(__import__("pathlib").Path(__file__).parent.parent / "models" / "room1.toml")
    res = mo.solve_placement(sc, 8, time_limit=0.5)
    assert res.status == "time_limit" and not res.success
    hs = mo.solve_placement(sc, 8, time_limit=0.5, solver="highs")
    assert hs.status == "time_limit" and 1.0 >= hs.bound >= hs.coverage
    assert len(res.markers) == 8
    assert res.bound is not None and 1.0 >= res.bound >= res.coverage
    assert res.coverage >= res.info["greedy_start"] - 1e-12  # never worse than the start it was given


def test_every_engine_certifies_the_same_optimum():
    # the default engine is SCIP's tree (placement/options.py DEFAULT_SOLVER); all three agree
    sc = _tiny(interest=[{"points": [[3, 2], [6, 2], [6, 4], [3, 4]], "weight": 2.0}])
    for M in (2, 5):
        a = mo.solve_placement(sc, M)
        assert a.info["solver"] == "scip" and a.status == "optimal"
        for solver in ("branch-and-cut", "highs"):
            b = mo.solve_placement(sc, M, solver=solver)
            assert b.status == "optimal" and b.info["solver"] == solver
            assert a.covered_weight == pytest.approx(b.covered_weight, abs=1e-9)


def test_greedy_is_heuristic_and_never_above_the_certified_optimum():
    sc = _tiny()
    g = mo.solve_placement(sc, 3, method="greedy")
    assert g.status == "heuristic" and g.bound is None and g.gap is None
    assert g.covered_weight <= _brute_force(sc, 3) + 1e-9


def test_pyomo_and_cvxpy_models_agree_with_the_highspy_arrays():
    import pyomo.environ as pyo

    sc = _tiny()
    model = reduce_cover(slot_candidates(sc))
    for M in (2, 4):
        res = mo.solve_placement(sc, M, polish=False)  # the slot optimum, as the models
        m = build_pyomo(model, M)
        pyo.SolverFactory("highs").solve(m)
        assert pyo.value(m.coverage) == pytest.approx(res.covered_weight, abs=1e-6)
        cols, val, status = solve_cover_cvxpy(model, M)
        assert status == "optimal" and val == pytest.approx(res.covered_weight, abs=1e-6)
        assert model.covered_weight(cols) == pytest.approx(val, abs=1e-6)


def test_reductions_keep_the_optimum():
    sc = _tiny(interest=[{"points": [[0, 0], [2, 0], [2, 2], [0, 2]], "weight": 3.0}])
    cand = slot_candidates(sc)
    full = reduce_cover(cand, aggregate=False, dominance=False)
    red = reduce_cover(cand)
    assert red.n_rows < full.n_rows
    for M in (1, 3):
        a = solve_cover_cvxpy(full, M)[1]
        b = solve_cover_cvxpy(red, M)[1]
        assert a == pytest.approx(b, abs=1e-6)


def test_lp_slot_values_price_the_lp_bound():
    sc = _tiny()
    model = reduce_cover(slot_candidates(sc))
    v = slot_values(model, 3)
    res = mo.solve_placement(sc, 3, polish=False)
    assert v.lp_bound >= res.covered_weight - 1e-6  # the LP relaxation bounds the slot optimum
    assert np.all(v.value >= -1e-9) and v.value.max() > 0


def test_cli_solve_writes_layout_that_evaluate_reads(tmp_path, capsys):
    sc_path = tmp_path / "tiny.json"
    from markeropt.io.scenario_file import save_scenario

    sc = _tiny()
    save_scenario(sc, sc_path)
    lay = tmp_path / "layout.json"
    assert main(["-q", "solve", str(sc_path), "-M", "2", "--json", str(lay), "--plot", str(tmp_path / "l.png")]) == 0
    data = json.loads(lay.read_text())
    assert data["status"] == "optimal" and data["M"] == 2 and len(data["markers"]) == 2
    assert set(data) >= {"markers", "coverage", "covered_weight", "total_weight", "bound", "gap", "status", "method", "runtime_s", "scenario"}
    out = tmp_path / "ev.json"
    assert main(["evaluate", str(sc_path), str(lay), "--json", str(out)]) == 0
    ev = json.loads(out.read_text())
    assert ev["coverage"] == pytest.approx(data["coverage"], abs=1e-12)
    # markers given by position and normal only evaluate the same
    pos = {"markers": [{k: m[k] for k in ("x", "y", "nx", "ny")} for m in data["markers"]]}
    (tmp_path / "pos.json").write_text(json.dumps(pos))
    assert main(["evaluate", str(sc_path), str(tmp_path / "pos.json"), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["coverage"] == pytest.approx(data["coverage"], abs=1e-12)
    assert (tmp_path / "l.png").stat().st_size > 10_000


def test_evaluate_rejects_markers_off_the_walls(tmp_path, capsys):
    from markeropt.io.scenario_file import save_scenario

    sc_path = tmp_path / "tiny.json"
    save_scenario(_tiny(), sc_path)
    (tmp_path / "bad.json").write_text(json.dumps({"markers": [{"wall": 0, "face": "left", "offset_m": 5.99}]}))
    assert main(["evaluate", str(sc_path), str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"markeropt: error: {tmp_path / 'bad.json'}: markers[0].offset_m: offset 5.99 m is outside")
    (tmp_path / "bad2.json").write_text(json.dumps({"markers": [{"x": 3.0, "y": 2.0, "nx": 0, "ny": 1}]}))
    assert main(["evaluate", str(sc_path), str(tmp_path / "bad2.json")]) == 2
    assert "no mountable wall face at (3.0, 2.0)" in capsys.readouterr().err


def test_solve_refuses_bad_arguments():
    sc = _tiny()
    with pytest.raises(mo.SolverError, match="`M` must be a whole number ≥ 1"):
        mo.solve_placement(sc, 0)
    with pytest.raises(mo.SolverError, match="`method` must be one of"):
        mo.solve_placement(sc, 1, method="magic")
    with pytest.raises(mo.SolverError, match="option 'colour' does not apply to method 'milp'"):
        mo.solve_placement(sc, 1, colour="red")


def test_cli_plot_value_draws_lp_prices(tmp_path):
    from markeropt.io.scenario_file import save_scenario

    sc_path = tmp_path / "tiny.json"
    save_scenario(_tiny(), sc_path)
    out = tmp_path / "value.png"
    assert main(["-q", "solve", str(sc_path), "-M", "2", "--plot-value", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_curve_tabulates_certified_coverage(tmp_path, capsys):
    from markeropt.io.scenario_file import save_scenario

    sc_path = tmp_path / "tiny.json"
    save_scenario(_tiny(), sc_path)
    out = tmp_path / "curve.json"
    assert main(["-q", "curve", str(sc_path), "--M", "1:3", "--json", str(out), "--plot", str(tmp_path / "c.png")]) == 0
    rows = json.loads(out.read_text())["results"]
    cov = [r["coverage"] for r in rows]
    assert [r["M"] for r in rows] == [1, 2, 3] and all(r["info"]["slot_status"] == "optimal" for r in rows)
    assert cov == sorted(cov)  # more markers never cover less
    assert rows[2]["info"]["slot_covered_weight"] == pytest.approx(_brute_force(_tiny(), 3), abs=1e-9)
    # one bound per row, over continuous positions: never below the coverage printed beside it
    assert all(r["bound_scope"] == "continuous" and r["bound"] >= r["coverage"] >= r["info"]["slot_coverage"] - 1e-12
               for r in rows)


def test_prefix_sum_model_has_the_same_optimum():
    from markeropt.solvers.highs_model import build_highs

    sc = _tiny(markers={"slot_spacing_m": 0.4, "min_separation_m": 0.9})
    model = reduce_cover(slot_candidates(sc))
    for M in (2, 3):
        values = []
        for prefix in (False, True):
            h, _ = build_highs(model, M, prefix=prefix)
            h.run()
            values.append(h.getInfo().objective_function_value)
        assert values[0] == pytest.approx(values[1], abs=1e-6)
        assert values[0] == pytest.approx(_brute_force(sc, M), abs=1e-6)
