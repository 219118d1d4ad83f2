"""Issue 9's two halves together: zones with marker types (file round trip, info, budget, evaluate
with typed markers, --min-views and --fine), trajectories against never-fly zones, typed markers in
the EKF's visibility and WhyCon rings in the marker kit."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import markeropt as mo
from markeropt.cli.main import main
from markeropt.errors import ScenarioError, SolverError
from markeropt.coverage.fine import fine_poses
from markeropt.localization import marker_set, visible_markers
from markeropt.io.scenario_file import load_scenario, save_scenario, scenario_from_dict
from markeropt.model.geometry import path_enters_polygon

NO_FLY = [[0, 0], [1.5, 0], [1.5, 1.5], [0, 1.5]]
EAST = [[4.5, 0], [6, 0], [6, 4], [4.5, 4]]


def _dict(must_cover=True, trajectory=((2, 2), (5, 2), (5, 3))):
    zones = [{"kind": "never_fly", "points": NO_FLY}]
    if must_cover:
        zones.append({"kind": "must_cover", "name": "east", "points": EAST, "min_coverage": 0.5, "min_views": 2})
    return {
        "name": "combo",
        "camera": {"fov_deg": 94.0, "range_m": 2.5},
        "markers": {"slot_spacing_m": 1.0},
        "poses": {"random": 60, "seed": 3, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [6, 0], [6, 4], [0, 4]]}],
        "zone": zones,
        "marker_type": [{"name": "ArUco", "cost": 1.0}, {"name": "WhyCon", "cost": 2.0},
                        {"name": "special", "range_m": 3.0, "cost": 1.5}],
        "trajectory": [{"name": "t", "waypoints": [list(p) for p in trajectory]}],
    }


def _literal_views(sc, markers):
    views = np.zeros(len(mo.site_of(sc).poses), dtype=np.int64)
    for m in markers:
        view = sc if m.type is None else mo.site_of(sc).type_scenarios[m.type]
        views += mo.sees(view, [m.x, m.y], [m.nx, m.ny], [m.wall])[:, 0]
    return views


def test_zones_and_marker_types_round_trip_and_info(tmp_path, capsys):
    sc = scenario_from_dict(_dict(), tmp_path / "x.toml")
    for name in ("s.toml", "s.json"):
        save_scenario(sc, tmp_path / name)
        back = load_scenario(tmp_path / name)
        assert back == sc and back.zones == sc.zones and back.marker_types == sc.marker_types
        assert [t.range_m for t in back.marker_types] == [4.4, 13.181, 3.0]  # built-in ranges written out
    assert main(["info", str(tmp_path / "s.toml"), "--json", str(tmp_path / "info.json")]) == 0
    out = capsys.readouterr().out
    assert "WhyCon (range 13.181 m, cost 2)" in out and "zone[1] east: must-cover: ≥ 50 % of its pose weight sees ≥ 2" in out
    info = json.loads((tmp_path / "info.json").read_text())
    assert [z["kind"] for z in info["zones"]] == ["never_fly", "must_cover"] and info["zones"][1]["min_views"] == 2
    assert [t["name"] for t in info["marker_types"]] == ["ArUco", "WhyCon", "special"]


def test_budget_with_never_fly_works_and_with_must_cover_is_refused(tmp_path, capsys):
    with pytest.raises(SolverError, match="must-cover zones"):
        mo.solve_placement(scenario_from_dict(_dict()), budget=5)
    path = tmp_path / "s.toml"
    save_scenario(scenario_from_dict(_dict()), path)
    assert main(["solve", str(path), "--budget", "5"]) == 2
    assert "budget: a budget cannot be combined with must-cover zones" in capsys.readouterr().err

    sc = scenario_from_dict(_dict(must_cover=False))
    assert not mo.model.geometry.points_in_polygon(mo.site_of(sc).poses.xy, NO_FLY).any()  # the never-fly poses are gone
    res = mo.solve_placement(sc, budget=6)
    assert res.status == "optimal" and res.info["cost"] <= 6 and all(m.type for m in res.markers)
    # the reported coverage is that of the typed layout, by the literal point test
    views = _literal_views(sc, res.markers)
    assert res.covered_weight == pytest.approx(mo.site_of(sc).poses.weight[views >= 1].sum())


def test_evaluate_typed_layout_with_zones_min_views_and_fine(tmp_path, capsys):
    sc = scenario_from_dict(_dict())
    path = tmp_path / "s.toml"
    save_scenario(sc, path)
    types = ["WhyCon", "special", "ArUco", None]
    slots = mo.site_of(sc).slots
    markers = [mo.site.markers.marker_on_face(sc, int(slots.face[s]), float(slots.offset[s]), t)
               for s, t in zip((1, 8, 14, 20), types)]
    layout = tmp_path / "lay.json"
    layout.write_text(json.dumps({"objective": "min_markers", "markers": [m.to_dict() for m in markers]}))
    out = tmp_path / "ev.json"
    assert main(["evaluate", str(path), str(layout), "--min-views", "2", "--fine", "3000", "--seed", "4",
                 "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    ev = json.loads(out.read_text())
    views, w = _literal_views(sc, markers), mo.site_of(sc).poses.weight
    assert ev["coverage"] == pytest.approx(w[views >= 2].sum() / w.sum())
    assert ev["coverage_by_views"]["1"] == pytest.approx(w[views >= 1].sum() / w.sum())
    inside = mo.model.geometry.points_in_polygon(mo.site_of(sc).poses.xy, EAST)
    zone_cov = w[inside & (views >= 2)].sum() / w[inside].sum()
    assert ev["zones"][0]["coverage"] == pytest.approx(zone_cov) and ev["zones"][0]["satisfied"] == (zone_cov >= 0.5)
    assert ev["fine"]["min_views"] == 2 and ev["fine"]["n"] == 3000 and ev["fine"]["low"] <= ev["fine"]["coverage"] <= ev["fine"]["high"]
    assert "must-cover zone[1] (east)" in printed
    # the fine sample avoids the never-fly zone and honours the types: a WhyCon marker alone is seen
    # by more fine poses than the same marker untyped (camera range 2.5 m)
    fine_w = mo.fine_coverage(sc, markers[:1], 2000).coverage
    fine_u = mo.fine_coverage(sc, [mo.site.markers.marker_on_face(sc, int(slots.face[1]), float(slots.offset[1]))], 2000).coverage
    assert fine_w > fine_u
    poses = fine_poses(sc, 2000)
    assert not mo.model.geometry.points_in_polygon(poses.xy, NO_FLY).any()


@pytest.mark.parametrize("waypoints, msg", [
    ([[2, 2], [1, 1], [5, 3]], "waypoint 1 (1, 1) is inside never-fly zone[0] (zone 1)"),
    ([[0.5, 2], [2, 0.5]], "the leg from waypoint 0 (0.5, 2) to 1 (2, 0.5) is inside never-fly zone[0]"),
])
def test_trajectory_into_a_never_fly_zone_is_refused(waypoints, msg):
    with pytest.raises(ScenarioError, match=r"trajectory\[0\]\.waypoints") as e:
        scenario_from_dict(_dict(trajectory=waypoints))
    assert msg in str(e.value)
    scenario_from_dict(_dict(trajectory=[[0.2, 1.5], [1.5, 1.5], [1.5, 3.0]]))  # along the zone's edge: allowed


def test_path_enters_polygon_is_exact():
    sq = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert path_enters_polygon([[2, 2], [3, 3]], sq) is None
    assert path_enters_polygon([[-1, 0.5], [2, 0.5]], sq) == (0, "leg")  # both ends outside, through the middle
    assert path_enters_polygon([[-0.5, 0.6], [0.6, -0.5]], sq) == (0, "leg")  # clips a corner
    assert path_enters_polygon([[-0.6, 0.5], [0.5, -0.6]], sq) is None  # passes the corner outside
    assert path_enters_polygon([[-1, 0], [2, 0], [2, 3], [0.5, 0.5]], sq) == (3, "waypoint")
    assert path_enters_polygon([[-1, -1], [0, 0], [0, 2]], sq) is None  # touching a corner and an edge


def test_ekf_sees_typed_markers_with_their_range():
    sc = scenario_from_dict(_dict(must_cover=False))
    f = mo.site_of(sc).faces.index(2, "left")  # north wall, facing south
    far = np.array([[3.0, 0.6]])  # 3.4 m from the marker, beyond the camera's 2.5 m
    yaw = np.array([np.pi / 2])  # looking north at it
    typed = marker_set(sc, [mo.site.markers.marker_on_face(sc, f, 3.0, "WhyCon")])
    plain = marker_set(sc, [mo.site.markers.marker_on_face(sc, f, 3.0)])
    short = marker_set(sc, [mo.site.markers.marker_on_face(sc, f, 3.0, "special")])
    assert visible_markers(sc, typed, far, yaw).tolist() == [[True]]
    assert visible_markers(sc, plain, far, yaw).tolist() == [[False]]
    assert visible_markers(sc, short, far, yaw).tolist() == [[False]]
    assert visible_markers(sc, short, np.array([[3.0, 1.5]]), yaw).tolist() == [[True]]  # 2.5 m < 3 m


def test_kit_prints_whycon_rings_and_types(tmp_path):
    pdfium = pytest.importorskip("pypdfium2")
    cv2 = pytest.importorskip("cv2")
    from PIL import Image

    from markeropt.reports.kit import make_kit
    from markeropt.reports.kit.maps import WHYCON_INNER_RATIO

    types = ["whycon", "special", None]  # the name is matched case-insensitively
    sc = scenario_from_dict({**_dict(must_cover=False), "marker_type": [
        {"name": "whycon", "cost": 2.0}, {"name": "special", "range_m": 3.0, "cost": 1.5}]})
    markers = [{"wall": 0, "face": "left", "offset_m": o, **({"type": t} if t else {})} for o, t in zip((1.0, 3.0, 5.0), types)]
    kit = make_kit(sc, markers, tmp_path / "kit", size_m=0.12, quiet_zone_m=0.02)
    rows = list(csv.DictReader(kit.files["csv"].open()))
    assert [(r["type"], r["printed_as"]) for r in rows] == [("whycon", "WhyCon"), ("special", "ArUco"), ("", "ArUco")]
    md = kit.files["markdown"].read_text()
    assert "| 0 | whycon (WhyCon) |" in md and "| 1 | special (ArUco) |" in md and "| 2 | ArUco |" in md
    dpi = 100
    doc = pdfium.PdfDocument(str(kit.files["pdf"]))
    assert len(doc) == 3
    pages = [np.array(p.render(scale=dpi / 72).to_pil().convert("L")) for p in doc]
    doc.close()
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), cv2.aruco.DetectorParameters())
    # page 0: a ring of outer diameter 120 mm, dark between the radii, white at the centre; no ArUco
    ring = pages[0] < 128
    px_mm = dpi / 25.4
    upper = ring[: ring.shape[0] // 2]  # the marker is in the page's upper half, the text below
    ys = np.flatnonzero(upper.sum(axis=1) > 10 * px_mm)  # rows and columns crossing the ring, not "TOP"
    xs = np.flatnonzero(upper.sum(axis=0) > 10 * px_mm)
    cy, cx = (ys.min() + ys.max()) / 2, (xs.min() + xs.max()) / 2
    assert (xs.max() - xs.min()) / px_mm == pytest.approx(120.0, abs=3.0)  # chords of ≥ 10 mm
    yy, xx = np.mgrid[: ring.shape[0], : ring.shape[1]]
    r_mm = np.hypot(yy - cy, xx - cx) / px_mm
    mid = (60.0 * (1 + WHYCON_INNER_RATIO)) / 2  # halfway between inner and outer radius
    assert ring[np.abs(r_mm - mid) < 1.0].mean() > 0.99
    assert not ring[r_mm < 60.0 * WHYCON_INNER_RATIO - 1.0].any()  # white centre
    assert not ring[(r_mm > 61.0) & (r_mm < 75.0)].any()  # white quiet zone around it
    ids = detector.detectMarkers(pages[0])[1]
    assert ids is None or len(ids) == 0
    # pages 1 and 2: ArUco, decoding to their ids
    for k in (1, 2):
        assert detector.detectMarkers(pages[k])[1].ravel().tolist() == [k]
    with Image.open(kit.files["png"] / "marker_0.png") as im:
        a = np.array(im)
    n = a.shape[0]
    assert a[n // 2, n // 2] == 255 and a[n // 2, int(n / 2 + 0.35 * n * 120 / 160)] == 0  # white centre, black ring
    assert json.loads(kit.files["json"].read_text())["markers"][0]["type"] == "whycon"


def test_front_with_must_cover_zones_starts_at_the_first_feasible_M(capsys, tmp_path):
    from markeropt.placement.pareto import implied_minimum, pareto_front

    sc = scenario_from_dict(_dict())  # must-cover: half of the east strip sees ≥ 2 markers
    front = pareto_front(sc, range(1, 6), [0.3])
    pts = {p.M: p for p in front.points if p.kind == "max_coverage"}
    first = min(M for M, p in pts.items() if p.status != "infeasible")
    assert first > 1 and pts[first].status == "optimal"
    assert all(pts[M].status == "infeasible" and pts[M].on_front is False for M in range(1, first))
    assert pts[first].on_front is True  # M − 1 markers cannot even meet the zone: proven
    fewest = next(p for p in front.points if p.kind == "min_markers")
    M, proven = implied_minimum(front, 0.3)
    assert fewest.status == "optimal" and M == fewest.M and proven
    path = tmp_path / "s.toml"
    save_scenario(sc, path)
    assert main(["front", str(path), "--M", f"1:{first}"]) == 0
    cap = capsys.readouterr()
    assert f"on the front (proven: M − 1 cannot reach the coverage of M): M = {first}" in cap.out
    assert "infeasible (no layout meets the must-cover zones): M = 1" in cap.out and "some points are infeasible" in cap.err


def test_budget_with_plot_value_is_refused_before_solving(tmp_path, capsys):
    path = tmp_path / "s.toml"
    save_scenario(scenario_from_dict(_dict(must_cover=False)), path)
    out = tmp_path / "lay.json"
    assert main(["solve", str(path), "--budget", "4", "--json", str(out), "--plot-value", str(tmp_path / "v.png")]) == 2
    assert "--plot-value: the LP slot values are for a fixed M" in capsys.readouterr().err and not out.exists()


def test_curve_figure_keeps_infeasible_M_off_the_curve():
    from markeropt.reports.figures import figure_curve

    rows = [{"M": M, "coverage": 0.0, "bound": None, "status": "infeasible", "method": "milp"} for M in (1, 2)]
    rows += [{"M": 3, "coverage": 0.3, "bound": 0.3, "status": "optimal", "method": "milp"},
             {"M": 4, "coverage": 0.5, "bound": 0.5, "status": "optimal", "method": "milp"}]
    fig = figure_curve("combo", rows)
    ax, ax2 = fig.axes
    curve = ax.lines[0]
    assert list(curve.get_xdata()) == [3, 4] and list(curve.get_ydata()) == pytest.approx([30.0, 50.0])
    crosses = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [1, 2]
    assert [round(p.get_height(), 6) for p in ax2.patches] == pytest.approx([10.0, 20.0])  # 30 % over 3 markers, then +20
    assert list(ax2.get_xticks()) == [1, 2, 3, 4]


def test_flight_study_keeps_the_layout_types_for_every_baseline():
    from markeropt.localization.study import even_layout, random_layout, run_study

    sc = scenario_from_dict(_dict(must_cover=False))
    f = mo.site_of(sc).faces.index(2, "left")
    types = ["WhyCon", None, "special"]
    layout = [mo.site.markers.marker_on_face(sc, f, o, t).to_dict() for o, t in zip((1.0, 3.0, 5.0), types)]
    assert [m.type for m in random_layout(sc, 3, np.random.default_rng(0), types)] == types
    assert [m.type for m in even_layout(sc, 3, types)] == types
    study = run_study(sc, layout, runs=1, layouts=("given",))
    given = study.layouts["given"]
    assert [m.type for m in given.markers] == types
    # the steps with a marker in view are those the typed visibility says, not the camera's range
    truth = study.truths[0]
    seen = visible_markers(sc, marker_set(sc, layout), truth.xy, truth.yaw).sum(axis=1)
    assert np.asarray(given.n_seen[0])[0].tolist() == seen.tolist()
    # an independent side (visible_markers is what the study itself calls): the literal point test
    # `sees`, one marker at a time through its type's scenario (its range), on the flown poses.
    # Catches: the study counting views with the camera's range for every type, or dropping the type
    # of the given layout (both change the per-step counts of the 'special' marker, range 3 m > 2.5 m).
    from markeropt.site.poses import Poses
    from markeropt.site.visibility import sees

    flown = Poses.from_arrays(truth.xy, truth.yaw)
    per_type = mo.site_of(sc).type_scenarios
    ref = np.zeros(len(truth.xy), dtype=int)
    for m, t in zip(layout, types):
        sct = sc if t is None else per_type[t]
        ref += sees(sct, [[m["x"], m["y"]]], [[m["nx"], m["ny"]]], [m["wall"]], poses=flown)[:, 0]
    assert seen.tolist() == ref.tolist()
    plain = sees(sc, [[m["x"], m["y"]] for m in layout], [[m["nx"], m["ny"]] for m in layout],
                 [m["wall"] for m in layout], poses=flown).sum(axis=1)
    assert ref.sum() > plain.sum()  # the typed range matters on this flight
    untyped = visible_markers(sc, marker_set(sc, [{k: v for k, v in m.items() if k != "type"} for m in layout]), truth.xy, truth.yaw)
    assert seen.sum() > untyped.sum(axis=1).sum()  # the WhyCon marker is seen from farther


def test_budget_checks_its_limits_like_every_solve():
    """A bad time limit or thread count is one clear SolverError with a budget too, not a TypeError."""
    sc = scenario_from_dict(_dict(must_cover=False))
    for kw, key in (({"time_limit": "10"}, "time_limit"), ({"time_limit": -1}, "time_limit"), ({"threads": 0}, "threads")):
        with pytest.raises(SolverError, match=key):
            mo.solve_placement(sc, budget=2, **kw)


def test_first_fix_steps_must_be_a_whole_number():
    from markeropt.errors import MarkeroptError
    from markeropt.localization.simulate import FilterSettings

    for bad in (-1, 1.5, True):
        with pytest.raises(MarkeroptError, match="first_fix_steps"):
            FilterSettings(first_fix_steps=bad)
