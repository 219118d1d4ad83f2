"""Marker types with their own range, size and cost under a budget: brute force optima, independent
re-evaluation with the whole-marker test (``mo.sees_marker``: the literal point test sampled along the
marker, apart from the kernel), the fixed-M special case, file validation, the CLI."""
from __future__ import annotations

import itertools
import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

import markeropt as mo
from markeropt.cli.main import main
from markeropt.formulations.budget import budget_dominated
from markeropt.model.scenario import MarkerType
from markeropt.io.scenario_file import save_scenario, scenario_from_dict

from _factory import BOX, scenario

TYPES = [{"name": "short", "range_m": 1.2, "cost": 1.0}, {"name": "long", "range_m": 6.0, "cost": 1.5}]


def _tiny(types=TYPES, **kw):
    """A triangle room with ~10 slots and 40 random poses (one weighted region), camera range 2.5 m."""
    d = {
        "name": "tiny-types",
        "camera": {"fov_deg": 94.0, "range_m": 2.5},
        "markers": {"slot_spacing_m": 1.2},
        "poses": {"random": 40, "seed": 3, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [5, 0], [3.8, 3.6]]}],
        "interest": [{"points": [[0, 0], [2.5, 0], [2.5, 1.2], [0, 1.2]], "weight": 2.0}],
        "marker_type": types,
    }
    for k, v in kw.items():
        d[k] = {**d.get(k, {}), **v} if isinstance(v, dict) else v
    return scenario_from_dict(d)


def _literal_views(sc, markers) -> np.ndarray:
    """(K,) markers seen per pose, by the whole-marker test of the default model (``mo.sees_marker``:
    the literal point test at points along the marker's span), each marker with its own type's range
    and size (its typed scenario)."""
    site = mo.site_of(sc)
    views = np.zeros(len(site.poses), dtype=np.int64)
    for m in markers:
        view = sc if m.type is None else site.type_scenarios[m.type]
        views += mo.sees_marker(view, [site.faces.index(m.wall, m.face)], [m.offset_m])[:, 0]
    return views


def _brute_force(sc, budget, M=None):
    """Best covered weight over every assignment slot → {nothing, type 0, type 1, ...} within the
    budget (and count cap), respecting the minimum separation across types — the whole-marker test of
    the default model per typed scenario (``mo.sees_marker``), independent of the interval kernel."""
    slots, types, w = mo.site_of(sc).slots, sc.marker_types, mo.site_of(sc).poses.weight
    seen = [mo.sees_marker(mo.site_of(sc).type_scenarios[t.name], slots.face, slots.offset) for t in types]  # T × (K, S)
    masks = [[sum(1 << k for k in np.flatnonzero(seen[t][:, s])) for s in range(len(slots))] for t in range(len(types))]
    near = {s: set() for s in range(len(slots))}
    for a, b in slots.conflicts(sc.markers.min_separation_m):
        near[int(a)].add(int(b))
        near[int(b)].add(int(a))
    cap = len(slots) if M is None else M

    def weight(mask):
        return float(sum(w[k] for k in range(len(w)) if mask >> k & 1))

    def best(s, left, count, mask, used):  # depth-first over slots: leave s empty or give it a type
        if s == len(slots):
            return weight(mask)
        out = best(s + 1, left, count, mask, used)
        if count < cap and not near[s] & used:
            for t, typ in enumerate(types):
                if typ.cost <= left + 1e-12:
                    out = max(out, best(s + 1, left - typ.cost, count + 1, mask | masks[t][s], used | {s}))
        return out

    return best(0, float(budget), 0, 0, frozenset())


@pytest.mark.parametrize("solver", ["scip", "branch-and-cut", "highs"])
@pytest.mark.parametrize("budget, M", [(2.0, None), (3.5, None), (5.0, None), (5.0, 2)])
def test_budget_optimum_equals_brute_force(budget, M, solver):
    sc = _tiny()
    assert 8 <= len(mo.site_of(sc).slots) <= 16
    res = mo.solve_placement(sc, M, budget=budget, solver=solver)
    assert res.info["solver"] == solver
    assert res.status == "optimal" and res.bound >= res.coverage - 1e-12
    assert res.bound - res.coverage <= 1e-6 * res.coverage + 1e-12
    assert res.covered_weight == pytest.approx(_brute_force(sc, budget, M), abs=1e-9)
    cost = {t.name: t.cost for t in sc.marker_types}
    assert res.info["cost"] == pytest.approx(sum(cost[m.type] for m in res.markers)) and res.info["cost"] <= budget
    assert M is None or len(res.markers) <= M
    assert len({(m.wall, m.face, m.offset_m) for m in res.markers}) == len(res.markers)  # one marker per slot


def test_min_separation_holds_across_types_and_optimum_is_brute_force():
    sc = _tiny(markers={"slot_spacing_m": 1.2, "min_separation_m": 1.5})
    assert len(mo.site_of(sc).slots.conflicts(1.5)) > 0
    res = mo.solve_placement(sc, budget=6.0)
    assert res.status == "optimal"
    assert res.covered_weight == pytest.approx(_brute_force(sc, 6.0), abs=1e-9)
    by_face = {}
    for m in res.markers:
        by_face.setdefault((m.wall, m.face), []).append(m.offset_m)
    for offs in by_face.values():
        offs.sort()
        assert all(b - a >= 1.5 - 1e-9 for a, b in zip(offs, offs[1:]))


def test_a_larger_marker_type_is_seen_from_fewer_poses_at_the_same_slot():
    """Two types of one range, sides 0.10 and 0.20 m (the edge margin 0.10 holds a whole 0.20 m
    marker): at every slot the larger is seen from a subset of the poses that see the smaller, from
    strictly fewer at some, and each is exactly ``mo.sees_marker`` on its typed scenario (the span
    ±(side/2 + tolerance), sampled by the point test). Catches: a type's ``size_m`` dropped (both
    eroded by ``[markers] size_m``, 0.15), and a kernel whose per-type erosion disagrees with sampling."""
    sc = _tiny(types=[{"name": "small", "range_m": 2.5, "size_m": 0.10}, {"name": "big", "range_m": 2.5, "size_m": 0.20}])
    site = mo.site_of(sc)
    small, big = site.type_scenarios["small"], site.type_scenarios["big"]
    assert (small.markers.size_m, big.markers.size_m, sc.markers.size_m) == (0.10, 0.20, 0.15)
    assert big.markers.half_width() == pytest.approx(0.11) and small.markers.half_width() == pytest.approx(0.06)
    slots, faces = site.slots, site.faces
    seen = {}
    for name, view in (("small", small), ("big", big)):
        layouts = [[{"wall": int(slots.wall[s]), "face": faces.side[slots.face[s]], "offset_m": float(slots.offset[s]),
                     "type": name}] for s in range(len(slots))]
        kernel = np.column_stack([mo.evaluate_coverage(sc, lay, detail=True).views > 0 for lay in layouts])
        np.testing.assert_array_equal(kernel, mo.sees_marker(view, slots.face, slots.offset), err_msg=name)
        seen[name] = kernel
    assert np.all(seen["big"] <= seen["small"])  # a subset at every slot
    fewer = seen["big"].sum(axis=0) < seen["small"].sum(axis=0)
    assert fewer.any() and seen["big"].sum() < seen["small"].sum(), (seen["big"].sum(axis=0), seen["small"].sum(axis=0))


def test_mixed_layout_is_reevaluated_with_each_markers_own_range():
    sc = _tiny()
    res = mo.solve_placement(sc, budget=5.0)
    assert {m.type for m in res.markers} == {"short", "long"}  # a mixed layout
    views = _literal_views(sc, res.markers)
    w = mo.site_of(sc).poses.weight
    assert res.covered_weight == pytest.approx(float(w[views >= 1].sum()), abs=1e-9)
    ev = mo.evaluate_coverage(sc, res.markers, detail=True)
    np.testing.assert_array_equal(ev.views, views)
    # through the JSON layout: every marker records its type, and reads back to the same coverage
    data = json.loads(res.to_json())
    assert [m["type"] for m in data["markers"]] == [m.type for m in res.markers]
    assert mo.evaluate_coverage(sc, data["markers"]) == pytest.approx(res.coverage, abs=1e-12)
    # the same positions seen with the camera's own (short) range cover less
    untyped = [{k: v for k, v in m.items() if k != "type"} for m in data["markers"]]
    assert mo.evaluate_coverage(sc, untyped) < res.coverage


@pytest.mark.parametrize("M", [1, 3])
def test_budget_with_one_type_of_cost_one_is_the_fixed_M_problem(M):
    sc = _tiny(types=[{"name": "only", "range_m": 2.5, "cost": 1.0}])
    fixed = mo.solve_placement(replace(sc, marker_types=()), M, polish=False)  # on the slots, as the budget model
    res = mo.solve_placement(sc, budget=M)
    assert res.status == fixed.status == "optimal"
    assert res.covered_weight == pytest.approx(fixed.covered_weight, abs=1e-9)
    assert res.bound == pytest.approx(fixed.bound, abs=1e-6)
    # a type whose range differs from the camera's is the fixed-M problem of that range
    far = _tiny(types=[{"name": "far", "range_m": 4.0, "cost": 1.0}])
    ref = mo.solve_placement(replace(far, camera=replace(far.camera, range_m=4.0), marker_types=()), M, polish=False)
    assert mo.solve_placement(far, budget=M).covered_weight == pytest.approx(ref.covered_weight, abs=1e-9)


def test_dominance_needs_coverage_cost_and_conflicts():
    # columns 0..3 over rows 0..2; 1 ⊃ 0, 2 = 0, 3 = 0
    A = sp.csr_matrix(np.array([[1, 1, 1, 1], [0, 1, 0, 0], [0, 0, 0, 0]], dtype=float))
    cost = np.array([2.0, 2.0, 2.0, 1.0])
    # no conflicts: 0 and 2 are dominated by 1 (more rows, same cost); 3 is cheaper than all: kept
    dom = budget_dominated(A, cost, np.empty((0, 2), dtype=np.int64))
    assert dom.tolist() == [True, False, True, False]
    # a dearer superset does not dominate; of identical equal-cost 0, 2, 3 the lowest index survives
    dom = budget_dominated(A, np.array([1.0, 3.0, 1.0, 1.0]), np.empty((0, 2), dtype=np.int64))
    assert dom.tolist() == [False, False, True, True]
    # a dominator with a conflict its victim lacks cannot replace it (column 4 conflicts with 1)
    A5 = sp.hstack([A, sp.csr_matrix(np.array([[0], [1], [0]], dtype=float))]).tocsr()
    cf = np.array([[1, 4]])
    dom = budget_dominated(A5, np.array([1.0, 1.0, 5.0, 5.0, 1.0]), cf)
    assert not dom[0]  # rows(0) ⊂ rows(1), same cost, but 1 conflicts with 4 and 0 does not
    # two types at one slot share their neighbours: the cheaper superset dominates
    dom = budget_dominated(sp.csr_matrix(np.array([[1, 1], [0, 1]], dtype=float)), np.array([1.0, 1.0]), np.array([[0, 1]]))
    assert dom.tolist() == [True, False]


def test_dominance_drops_the_shorter_type_when_the_longer_is_no_dearer():
    sc = _tiny(types=[{"name": "short", "range_m": 2.0, "cost": 1.0}, {"name": "long", "range_m": 6.0, "cost": 1.0}])
    res = mo.solve_placement(sc, budget=3.0)
    assert res.info["model"]["columns_after_dominance"] <= len(mo.site_of(sc).slots)
    assert all(m.type == "long" for m in res.markers)
    assert res.covered_weight == pytest.approx(_brute_force(sc, 3.0), abs=1e-9)


def test_greedy_budget_is_a_heuristic_within_the_budget():
    sc = _tiny()
    g = mo.solve_placement(sc, budget=5.0, method="greedy")
    exact = mo.solve_placement(sc, budget=5.0)
    assert g.status == "heuristic" and g.bound is None
    assert g.info["cost"] <= 5.0 and g.covered_weight <= exact.covered_weight + 1e-9


def test_time_limit_is_never_optimal():
    sc = mo.load_scenario(__import__("pathlib").Path(__file__).parent.parent / "models" / "room1.toml")
    sc = replace(sc, marker_types=(MarkerType("aruco", 4.4, 1.0), MarkerType("whycon", 13.181, 3.0)))
    for solver in ("scip", "branch-and-cut", "highs"):
        res = mo.solve_placement(sc, budget=8, time_limit=1.0, solver=solver)
        assert res.status == "time_limit" and not res.success
        assert res.bound >= res.coverage and res.info["cost"] <= 8


def test_marker_type_file_validation():
    def bad(types, key, words):
        with pytest.raises(mo.ScenarioError) as e:
            scenario(marker_type=types, path="site.toml")
        assert e.value.key == key and e.value.path == "site.toml" and words in e.value.problem, str(e.value)

    bad([{"name": "a", "range_m": 3, "cost": 1}, {"name": "A", "range_m": 4, "cost": 2}], "marker_type[1].name", "duplicate")
    bad([{"name": "a", "range_m": 3, "cost": 0}], "marker_type[0].cost", "> 0")
    bad([{"name": "a", "range_m": -1, "cost": 1}], "marker_type[0].range_m", "> 0")
    bad([{"name": "a", "cost": 1}], "marker_type[0].range_m", "required")
    bad([{"range_m": 3, "cost": 1}], "marker_type[0].name", "required")
    bad([{"name": " ", "range_m": 3}], "marker_type[0].name", "empty")
    bad([{"name": "a", "range_m": 3, "price": 1}], "marker_type[0].price", "unknown key")
    bad([{"name": "a", "range_m": 3, "cost": "cheap"}], "marker_type[0].cost", "number")
    bad({"name": 7}, "marker_type[0].name", "string")
    sc = scenario(marker_type=[{"name": "ArUco"}, {"name": "whycon", "cost": 3}, {"name": "laser", "range_m": "inf"}])
    assert sc.marker_types == (MarkerType("ArUco", 4.4, 1.0), MarkerType("whycon", 13.181, 3.0), MarkerType("laser", float("inf"), 1.0))


def test_marker_types_round_trip_and_untyped_files_are_unchanged(tmp_path):
    sc = _tiny()
    for ext in ("toml", "json"):
        save_scenario(sc, tmp_path / f"s.{ext}")
        assert mo.load_scenario(tmp_path / f"s.{ext}") == sc
    plain = scenario()
    save_scenario(plain, tmp_path / "p.toml")
    assert "marker_type" not in (tmp_path / "p.toml").read_text()
    assert "type" not in mo.solve_placement(plain, 1).markers[0].to_dict()  # docs/reference/layout_file.md keys only


def test_budget_request_validation():
    plain, sc = scenario(path="site.toml"), _tiny()
    with pytest.raises(mo.SolverError, match="no \\[\\[marker_type\\]\\]") as e:
        mo.solve_placement(plain, budget=3)
    assert e.value.key == "budget" and e.value.path == "site.toml"
    for b in (0, -1.0, float("nan"), True, "3"):
        with pytest.raises(mo.SolverError, match="`budget` must be"):
            mo.solve_placement(sc, budget=b)
    with pytest.raises(mo.SolverError, match="buys no marker: the cheapest type, 'short', costs 1"):
        mo.solve_placement(sc, budget=0.5)
    with pytest.raises(mo.SolverError, match="'milp' or 'greedy'"):
        mo.solve_placement(sc, budget=3, method="sa")
    with pytest.raises(mo.SolverError, match="cap on the number"):
        mo.solve_placement(sc, 0, budget=3)
    with pytest.raises(mo.LayoutError, match="unknown marker type 'gold'") as e:
        mo.evaluate_coverage(sc, [{"wall": 0, "face": mo.site_of(sc).faces.side[0], "offset_m": 1.0, "type": "gold"}])
    assert e.value.key == "markers[0].type"


def test_cli_solve_budget_and_evaluate_typed_layout(tmp_path, capsys):
    sc = _tiny()
    path = tmp_path / "site.toml"
    save_scenario(sc, path)
    out = tmp_path / "layout.json"
    assert main(["-q", "solve", str(path), "--budget", "5", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    ref = mo.solve_placement(sc, budget=5.0)
    assert data["status"] == "optimal" and data["coverage"] == pytest.approx(ref.coverage, abs=1e-12)
    assert data["info"]["cost"] <= 5 and all("type" in m for m in data["markers"])
    assert data["M"] == len(data["markers"])
    text = capsys.readouterr().out
    assert "spent" in text and "long" in text
    ev = tmp_path / "ev.json"
    assert main(["-q", "evaluate", str(path), str(out), "--json", str(ev)]) == 0
    assert json.loads(ev.read_text())["coverage"] == pytest.approx(ref.coverage, abs=1e-12)
    info = tmp_path / "info.json"
    assert main(["-q", "info", str(path), "--json", str(info)]) == 0
    assert json.loads(info.read_text())["marker_types"] == [{"name": "short", "range_m": 1.2, "cost": 1.0},
                                                            {"name": "long", "range_m": 6.0, "cost": 1.5}]
    assert "marker types: short (range 1.2 m, cost 1), long (range 6 m, cost 1.5)" in capsys.readouterr().out
    # bad requests: one line naming the key, exit status 2
    plain = tmp_path / "plain.toml"
    save_scenario(scenario_from_dict(BOX), plain)
    capsys.readouterr()
    assert main(["-q", "solve", str(plain), "--budget", "3"]) == 2
    assert "budget: a budget needs marker types" in capsys.readouterr().err
    assert main(["-q", "solve", str(path)]) == 2
    assert "-M: give either -M N" in capsys.readouterr().err


@pytest.mark.parametrize("costs, budget, M", [((1.0, 1.5), 2.0, None), ((1.0, 1.5), 7.0, 5), ((1.0, 2.5, 4.0), 9.5, None), ((3.0,), 10.0, None)])
def test_budget_rows_keep_every_layout_and_cut_the_fractional_remainder(costs, budget, M):
    from markeropt.formulations.budget import budget_rows

    T = len(costs)
    type_of = np.repeat(np.arange(T), 3)  # three columns per type
    G, h = budget_rows(type_of, np.array(costs), budget, M)
    cap = 3 * T if M is None else M
    for x in itertools.product((0, 1), repeat=3 * T):  # every 0/1 layout within budget and cap is kept
        x = np.array(x, dtype=float)
        if x @ np.array(costs)[type_of] <= budget and x.sum() <= cap:
            assert np.all(G @ x <= h + 1e-9), (x, G @ x, h)
    # the LP point spending the whole budget on the dearest type is cut when the budget is not a multiple of it
    t = T - 1
    x = np.zeros(3 * T)
    x[type_of == t] = min(1.0, budget / costs[t] / 3)
    frac = budget / costs[t] - np.floor(budget / costs[t])
    if frac > 1e-9 and M is None and budget / costs[t] < 3:
        assert np.any(G @ x > h + 1e-6)


def test_budget_solve_closes_a_room_where_the_plain_budget_row_leaves_a_gap():
    sc = mo.load_scenario(__import__("pathlib").Path(__file__).parent.parent / "models" / "room1.toml")
    sc = replace(sc, marker_types=(MarkerType("aruco", 4.4, 1.0), MarkerType("whycon", 13.181, 1.5)))
    res = mo.solve_placement(sc, budget=2, time_limit=60)
    assert res.status == "optimal" and res.info["budget_rows"] == 2
    # 2 ArUco (the fixed-M optimum) or 1 WhyCon: the better of the two, certified
    two_aruco = mo.solve_placement(replace(sc, marker_types=()), 2, polish=False)
    one_whycon = mo.solve_placement(replace(sc, camera=replace(sc.camera, range_m=13.181), marker_types=()), 1, polish=False)
    assert res.covered_weight == pytest.approx(max(two_aruco.covered_weight, one_whycon.covered_weight), abs=1e-9)


def test_decimal_costs_that_add_up_to_the_budget_are_affordable():
    # 0.1 + 0.1 + 0.1 = 0.30000000000000004 > 0.3 in floating point: three markers must still fit
    sc = _tiny(types=[{"name": "dime", "range_m": 2.5, "cost": 0.1}])
    res = mo.solve_placement(sc, budget=0.3)
    fixed = mo.solve_placement(replace(sc, marker_types=()), 3, polish=False)
    assert res.status == "optimal" and len(res.markers) == 3
    assert res.covered_weight == pytest.approx(fixed.covered_weight, abs=1e-9)


def test_budget_runs_on_scip_by_default():
    sc = _tiny()
    res = mo.solve_placement(sc, budget=3.5)
    assert res.info["solver"] == "scip" and "SCIP" in res.message and res.status == "optimal"
