"""Objectives beyond eq. 13 against brute force: q-coverage, weighted, lexicographic, fewest markers,
zones; layouts re-evaluated independently; the CLI end to end."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.cli.main import main
from markeropt.placement.pareto import implied_minimum, pareto_front
from markeropt.io.scenario_file import save_scenario, scenario_from_dict

from _factory import scenario

ROOM = {
    "name": "micro",
    "camera": {"fov_deg": 94.0, "range_m": 3.0},
    "markers": {"slot_spacing_m": 0.6, "min_separation_m": 0.7},  # neighbouring slots conflict
    "poses": {"random": 40, "seed": 3, "clearance_m": 0.3},
    "boundary": [{"points": [[0, 0], [4, 0], [3.2, 3]]}],
}
CORNER = [[2.4, 0.0], [4.0, 0.0], [3.6, 1.5], [2.4, 1.5]]  # a zone in the east corner


def _room(**extra):
    return scenario_from_dict({**ROOM, **extra})


@pytest.fixture(scope="module")
def sc():
    return _room()


def _independent_sets(sc, max_size):
    """Every set of at most ``max_size`` slots that respects the min separation, by size, with
    each pose's number of views: (sizes, views (K × n_sets))."""
    A = mo.coverage_matrix(sc).toarray().astype(np.int16)
    n = A.shape[1]
    conflict = np.zeros((n, n), dtype=bool)
    for a, b in mo.site_of(sc).slots.conflicts(sc.markers.min_separation_m):
        conflict[a, b] = conflict[b, a] = True
    sets = []

    def grow(S, nxt):
        sets.append(S)
        if len(S) < max_size:
            for c in range(nxt, n):
                if not conflict[c, list(S)].any():
                    grow(S + (c,), c + 1)

    grow((), 0)
    views = np.stack([A[:, list(S)].sum(axis=1) for S in sets], axis=1)
    return np.array([len(S) for S in sets]), views


@pytest.fixture(scope="module")
def brute(sc):
    return _independent_sets(sc, 12)


def _W(sc, views, q, weight=None):
    w = mo.site_of(sc).poses.weight if weight is None else weight
    return w @ (views >= q)


def test_brute_force_reaches_every_independent_set(sc, brute):
    sizes, _ = brute
    assert sizes.max() < 12  # the enumeration is complete: no conflict-free set has 12 slots


@pytest.mark.parametrize("q,M", [(2, 2), (2, 3), (3, 3), (3, 4)])
def test_q_coverage_equals_brute_force(sc, brute, q, M):
    sizes, views = brute
    best = _W(sc, views[:, sizes <= M], q).max()
    res = mo.solve_placement(sc, M, min_views=q)
    assert res.status == "optimal" and res.objective == f"coverage>={q}" and len(res.markers) == M
    assert res.covered_weight == pytest.approx(best, abs=1e-9)
    assert mo.evaluate_coverage(sc, res.markers, min_views=q) == pytest.approx(res.coverage, abs=1e-12)
    assert res.coverage - 1e-12 <= res.bound <= res.coverage * (1 + 1e-6) + 1e-12
    assert res.info["coverage_by_views"][q] == pytest.approx(res.coverage)


@pytest.mark.parametrize("lam", [0.5, 3.0])
def test_weighted_equals_brute_force(sc, brute, lam):
    sizes, views = brute
    M, q = 3, 2
    sel = views[:, sizes <= M]
    best = (_W(sc, sel, 1) + lam * _W(sc, sel, q)).max()
    res = mo.solve_placement(sc, M, min_views=q, objective="weighted", redundancy_weight=lam)
    total = mo.site_of(sc).poses.total_weight
    assert res.status == "optimal"
    assert res.covered_weight == pytest.approx(best, abs=1e-9)
    assert res.coverage == pytest.approx(best / ((1 + lam) * total))
    c1, cq = mo.evaluate_coverage(sc, res.markers), mo.evaluate_coverage(sc, res.markers, min_views=q)
    assert (c1 + lam * cq) / (1 + lam) == pytest.approx(res.coverage, abs=1e-12)


@pytest.mark.parametrize("q,M", [(2, 3), (3, 4)])
def test_lexicographic_equals_brute_force(sc, brute, q, M):
    sizes, views = brute
    sel = views[:, sizes <= M]
    W1 = _W(sc, sel, 1)
    c_star = W1.max()
    best_q = _W(sc, sel[:, W1 == c_star], q).max()
    res = mo.solve_placement(sc, M, min_views=q, objective="lexicographic")
    assert res.status == "optimal" and res.info["stage1"]["status"] == "optimal"
    assert mo.evaluate_coverage(sc, res.markers) * mo.site_of(sc).poses.total_weight == pytest.approx(c_star, abs=1e-9)
    assert res.covered_weight == pytest.approx(best_q, abs=1e-9)
    # the lexicographic optimum gives up q-coverage for 1-coverage where the two conflict
    assert best_q <= _W(sc, sel, q).max()


@pytest.mark.parametrize("q,target", [(1, 0.5), (1, 0.8), (1, 0.95), (2, 0.6), (3, 0.4)])
def test_fewest_markers_is_minimal(sc, brute, q, target):
    sizes, views = brute
    reach = _W(sc, views, q) >= target * mo.site_of(sc).poses.total_weight - 1e-9
    m_star = int(sizes[reach].min())
    res = mo.solve_placement(sc, target_coverage=target, min_views=q)
    assert res.status == "optimal" and res.objective == "min_markers"
    assert res.M == len(res.markers) == m_star
    assert res.bound == m_star  # the MILP's proven lower bound: M − 1 markers cannot reach the target
    assert not reach[sizes == m_star - 1].any()  # ... and brute force agrees
    assert mo.evaluate_coverage(sc, res.markers, min_views=q) >= target - 1e-12
    assert f"no layout of {m_star - 1} markers" in res.info["minimal"]


def test_unreachable_targets_are_infeasible(sc, brute):
    sizes, views = brute
    best2 = _W(sc, views, 2).max() / mo.site_of(sc).poses.total_weight
    A = mo.coverage_matrix(sc).toarray()
    all_slots = mo.site_of(sc).poses.weight @ (A.sum(axis=1) >= 2) / mo.site_of(sc).poses.total_weight
    assert best2 < 0.9 < all_slots + 1e-12  # only the min separation makes 90 % unreachable
    res = mo.solve_placement(sc, target_coverage=0.9, min_views=2)
    assert res.status == "infeasible" and not res.markers and "90 %" in res.message
    # out of reach even with every slot: caught before the solver
    res = mo.solve_placement(sc, target_coverage=1.0, min_views=3)
    assert res.status == "infeasible" and "out of reach" in res.message


def test_pareto_front_certifies_every_point(sc, brute):
    sizes, views = brute
    front = pareto_front(sc, range(1, 7), targets=(0.5, 0.8, 1.0))
    W1 = _W(sc, views, 1) / mo.site_of(sc).poses.total_weight
    for p in front.points:
        assert p.certified
        if p.kind == "max_coverage":
            assert p.coverage == pytest.approx(W1[sizes <= p.M].max())
            assert p.on_front == (p.M == 1 or W1[sizes <= p.M].max() > W1[sizes <= p.M - 1].max())
        else:
            assert p.M == int(sizes[W1 >= p.target - 1e-12].min()) and p.on_front
            assert implied_minimum(front, p.target) == (p.M, True)


# ------------------------------------------------------------------------------------------- zones
def test_never_fly_zone_removes_poses():
    grid = {"grid_m": 0.5, "headings": 4, "clearance_m": 0.3}
    zone = [[0, 0], [2.2, 0], [2.2, 4], [0, 4]]
    free, fly = scenario(poses=grid), scenario(poses=grid, zone=[{"kind": "never_fly", "points": zone}])
    inside = mo.model.geometry.points_in_polygon(mo.site_of(free).poses.xy, zone)
    assert 0 < inside.sum() < len(mo.site_of(free).poses)
    assert len(mo.site_of(fly).poses) == len(mo.site_of(free).poses) - inside.sum()
    assert not mo.model.geometry.points_in_polygon(mo.site_of(fly).poses.xy, zone).any()
    # random poses are drawn outside the zone: K is kept
    rnd = scenario(poses={"random": 300, "seed": 2}, zone=[{"kind": "never_fly", "points": zone}])
    assert len(mo.site_of(rnd).poses) == 300 and not mo.model.geometry.points_in_polygon(mo.site_of(rnd).poses.xy, zone).any()


@pytest.mark.parametrize("share,q,M", [(1.0, 1, 4), (0.5, 2, 4)])
def test_must_cover_zone_is_met_and_optimal(share, q, M):
    sc = _room(zone=[{"kind": "must_cover", "points": CORNER, "min_coverage": share, "min_views": q}])
    sizes, views = _independent_sets(sc, M)
    zw = np.where(mo.model.geometry.points_in_polygon(mo.site_of(sc).poses.xy, CORNER), mo.site_of(sc).poses.weight, 0.0)
    ok = _W(sc, views, q, zw) >= share * zw.sum() - 1e-9
    best = _W(sc, views[:, ok & (sizes <= M)], 1).max()
    unconstrained = _W(sc, views[:, sizes <= M], 1).max()
    assert best < unconstrained  # the zone costs coverage: the constraint binds
    res = mo.solve_placement(sc, M)
    assert res.status == "optimal" and res.covered_weight == pytest.approx(best, abs=1e-9)
    views_res = mo.evaluate_coverage(sc, res.markers, detail=True).views
    assert zw[views_res >= q].sum() >= share * zw.sum() - 1e-9
    assert res.info["zones"][0]["satisfied"]


def test_must_cover_zone_infeasible_with_too_few_markers():
    sc = _room(zone=[{"kind": "must_cover", "points": CORNER, "min_coverage": 0.5, "min_views": 2}])
    sizes, views = _independent_sets(sc, 3)
    zw = np.where(mo.model.geometry.points_in_polygon(mo.site_of(sc).poses.xy, CORNER), mo.site_of(sc).poses.weight, 0.0)
    assert not (_W(sc, views, 2, zw) >= 0.5 * zw.sum() - 1e-9).any()  # no 3 markers can do it
    res = mo.solve_placement(sc, 3)
    assert res.status == "infeasible" and "zone[0]" in res.message and not res.success
    with pytest.raises(mo.SolverError, match="method='milp'"):
        mo.solve_placement(sc, 3, method="greedy")


def test_zones_round_trip_and_bad_input(tmp_path):
    zones = [{"kind": "never_fly", "points": [[0, 0], [1, 0], [1, 1]]},
             {"kind": "must_cover", "name": "dock", "points": [[4, 1], [5, 1], [5, 3], [4, 3]], "min_coverage": 0.9, "min_views": 2}]
    sc = scenario(zone=zones)
    for name in ("s.toml", "s.json"):
        save_scenario(sc, tmp_path / name)
        assert mo.load_scenario(tmp_path / name) == sc
    bad = [
        ({"points": [[0, 0], [1, 0], [1, 1]]}, "zone[0].kind: is required"),
        ({"kind": "no_go", "points": [[0, 0], [1, 0], [1, 1]]}, "zone[0].kind: must be one of 'never_fly', 'must_cover'"),
        ({"kind": "never_fly", "min_coverage": 0.5, "points": [[0, 0], [1, 0], [1, 1]]}, "zone[0].min_coverage: applies to"),
        ({"kind": "must_cover", "min_coverage": 1.5, "points": [[1, 1], [2, 1], [2, 2]]}, "zone[0].min_coverage: is a share"),
        ({"kind": "must_cover", "min_views": 0, "points": [[1, 1], [2, 1], [2, 2]]}, "zone[0].min_views: must be > 0"),
        ({"kind": "must_cover", "points": [[0, 0], [1, 1], [2, 2]]}, "zone[0].points: polygon is degenerate"),
        ({"kind": "must_cover", "points": [[10, 10], [11, 10], [11, 11]]}, "zone[0]: must-cover zone contains no pose"),
        ({"kind": "never_fly", "points": [[-1, -1], [7, -1], [7, 5], [-1, 5]]}, "zone: no pose is left outside"),
        ({"kind": "never_fly", "points": [[0, 0], [1, 0], [1, 1]], "colour": "red"}, "zone[0].colour: unknown key"),
    ]
    for z, msg in bad:
        with pytest.raises(mo.ScenarioError, match=msg.replace("(", r"\(").replace("[", r"\[")):
            scenario(zone=[z])


# --------------------------------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def room_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("obj") / "micro.toml"
    save_scenario(_room(), path)
    return path


def test_cli_min_views_and_evaluate(room_file, tmp_path, capsys, brute, sc):
    sizes, views = brute
    out = tmp_path / "layout.json"
    assert main(["-q", "solve", str(room_file), "-M", "3", "--min-views", "2", "--json", str(out)]) == 0
    lay = json.loads(out.read_text())
    assert lay["objective"] == "coverage>=2" and lay["status"] == "optimal"
    assert lay["covered_weight"] == pytest.approx(_W(sc, views[:, sizes <= 3], 2).max())
    capsys.readouterr()
    ev = tmp_path / "ev.json"
    assert main(["-q", "evaluate", str(room_file), str(out), "--min-views", "2", "--json", str(ev)]) == 0
    assert "with ≥ 2 markers each" in capsys.readouterr().out
    assert json.loads(ev.read_text())["coverage"] == pytest.approx(lay["coverage"], abs=1e-12)
    assert main(["-q", "solve", str(room_file), "-M", "3", "--min-views", "2", "--objective", "lexicographic"]) == 0
    assert "lexicographic" in capsys.readouterr().out


def test_cli_target_and_front(room_file, tmp_path, capsys):
    png = tmp_path / "layout.png"
    assert main(["-q", "solve", str(room_file), "--target", "0.8", "--plot", str(png)]) == 0
    assert png.stat().st_size > 0
    text = capsys.readouterr().out
    assert "M = 3 markers (proven ≥ 3)" in text and "no layout of 2 markers reaches the target" in text
    js = tmp_path / "front.json"
    assert main(["-q", "front", str(room_file), "--M", "1:4", "--targets", "0.5,0.8", "--json", str(js)]) == 0
    pts = json.loads(js.read_text())["points"]
    assert [(p["kind"], p["M"], p["certified"]) for p in pts] == [
        ("max_coverage", 1, True), ("max_coverage", 2, True), ("max_coverage", 3, True), ("max_coverage", 4, True),
        ("min_markers", 2, True), ("min_markers", 3, True)]
    assert main(["-q", "solve", str(room_file), "--target", "0.9", "--min-views", "2"]) == 1
    assert "infeasible" in capsys.readouterr().err


@pytest.mark.parametrize("argv,msg", [
    (["-M", "2", "--target", "0.5"], "-M: give either -M N"),
    ([], "-M: give either -M N"),
    (["--target", "1.5"], "--target: must be a share"),
    (["-M", "2", "--min-views", "0"], "--min-views: must be a whole number ≥ 1"),
    (["-M", "2", "--objective", "weighted"], "--objective: weighted combines"),
    (["-M", "2", "--min-views", "2", "--objective", "weighted", "--redundancy-weight", "-1"], "--redundancy-weight: must be > 0"),
    (["-M", "2", "--min-views", "2", "--method", "sa"], "method: min_views, objective"),
])
def test_cli_bad_input(room_file, capsys, argv, msg):
    assert main(["-q", "solve", str(room_file), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("markeropt: error: ") and msg in err and "Traceback" not in err


def test_api_bad_input(sc):
    for kw, msg in [(dict(M=2, target_coverage=0.5), "not both"), (dict(M=2, min_views=0), "min_views"),
                    (dict(target_coverage=0.0), "target_coverage"), (dict(M=2, objective="pareto"), "objective"),
                    (dict(target_coverage=0.5, min_views=2, objective="weighted"), "does not apply"), (dict(), "`M`")]:
        with pytest.raises(mo.SolverError, match=msg):
            mo.solve_placement(sc, **kw)


# ------------------------------------------------------------------------------------ time limits
@pytest.fixture(scope="module")
def room1():
    return mo.load_scenario(Path(__file__).parent.parent / "models" / "room1.toml")


def test_time_limits_are_never_optimal(room1):
    r = mo.solve_placement(room1, 8, min_views=2, time_limit=1.0)
    assert r.status == "time_limit" and r.bound > r.coverage
    assert mo.evaluate_coverage(room1, r.markers, min_views=2) == pytest.approx(r.coverage, abs=1e-12)
    lex = mo.solve_placement(room1, 8, min_views=2, objective="lexicographic", time_limit=1.0)
    assert lex.status == "time_limit" and "stage 1 NOT certified" in lex.message
    sc_ = mo.solve_placement(room1, target_coverage=0.75, time_limit=1.0)
    assert sc_.status == "time_limit" and sc_.bound < sc_.M
    assert mo.evaluate_coverage(room1, sc_.markers) >= 0.75


@pytest.mark.parametrize("q", [1, 2, 3])
def test_swap_search_ends_at_a_one_swap_optimum_of_q_coverage(sc, q):
    from markeropt.formulations.multicover import multicover_model, views_per_row
    from markeropt.solvers.greedy import greedy_swap

    model = multicover_model(mo.candidates.slot_candidates(sc), {q})
    cols = greedy_swap(model, 4, q=q)
    conflicts = {tuple(sorted(p)) for p in model.conflicts.tolist()}

    def W(S):
        return model.weight[views_per_row(model, S) >= q].sum()

    here = W(cols)
    for o in range(len(cols)):
        for i in set(range(model.n_cols)) - set(cols.tolist()):
            S = [c for c in cols if c != cols[o]] + [i]
            if any(tuple(sorted((i, c))) in conflicts for c in S[:-1]):
                continue
            assert W(S) <= here + 1e-9  # no single swap improves: the Δ formula counts every case


def test_fewer_markers_than_views_is_proven_zero_at_once(sc):
    res = mo.solve_placement(sc, 2, min_views=3)
    assert res.status == "optimal" and res.coverage == 0.0 and res.bound == 0.0
    zoned = _room(zone=[{"kind": "must_cover", "points": CORNER, "min_coverage": 0.5, "min_views": 3}])
    res = mo.solve_placement(zoned, 2)
    assert res.status == "infeasible" and "out of reach" in res.message


def test_pose_file_rows_in_never_fly_zones_are_dropped_and_evaluate_reports_zones(tmp_path, capsys):
    (tmp_path / "poses.csv").write_text("x,y,yaw_deg,weight\n1,1,0,1\n5,1,90,2\n5,3,180,1\n")
    d = {**ROOM, "boundary": [{"points": [[0, 0], [6, 0], [6, 4], [0, 4]]}], "poses": {"file": "poses.csv"},
         "zone": [{"kind": "never_fly", "points": [[0, 0], [2, 0], [2, 2], [0, 2]]},
                  {"kind": "must_cover", "points": [[4, 0], [6, 0], [6, 4], [4, 4]], "min_coverage": 0.6}]}
    path = tmp_path / "room.toml"
    save_scenario(scenario_from_dict(d, tmp_path / "x.toml"), path)
    sc = mo.load_scenario(path)
    assert mo.site_of(sc).poses.xy.tolist() == [[5.0, 1.0], [5.0, 3.0]] and mo.site_of(sc).poses.weight.tolist() == [2.0, 1.0]
    res = mo.solve_placement(sc, 1)
    assert res.status == "optimal" and res.info["zones"][0]["satisfied"]
    lay = tmp_path / "lay.json"
    lay.write_text(res.to_json())
    capsys.readouterr()
    assert main(["-q", "evaluate", str(path), str(lay)]) == 0
    assert "must-cover zone[1] (zone 2)" in capsys.readouterr().out


def test_exact_candidates_are_refused_for_two_views(sc):
    with pytest.raises(mo.SolverError, match="candidates='exact' is exact for coverage by one marker only"):
        mo.solve_placement(sc, 3, min_views=2, candidates="exact")
    res = mo.solve_placement(sc, target_coverage=0.8, candidates="exact")  # q = 1: the robust cells
    assert res.status == "optimal" and res.info["candidates"]["kind"] == "robust cells" and res.M <= 3
    assert res.guarantee == "robust cells" and res.bound_scope == "slots"  # over those candidates only


def test_an_infeasible_zone_says_the_fewest_markers_that_meet_it():
    sc = _room(zone=[{"kind": "must_cover", "points": CORNER, "min_coverage": 0.5, "min_views": 2}])
    res = mo.solve_placement(sc, 2)
    n = res.info["fewest_markers"]
    assert res.status == "infeasible" and res.info["fewest_markers_proven"]
    assert f"the fewest markers that meet the zones: {n} (proven)" in res.message
    assert mo.solve_placement(sc, n).status == "optimal"  # n suffice ...
    assert mo.solve_placement(sc, n - 1).status == "infeasible"  # ... and n − 1 do not
