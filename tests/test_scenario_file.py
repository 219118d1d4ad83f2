"""Scenario files: loading, numbering of walls and faces, saving back, and every bad input of docs/reference/scenario_file.md."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.cli.main import main
from markeropt.io.scenario_file import save_scenario, scenario_from_dict

from _factory import BOX, scenario

MODELS = Path(__file__).resolve().parent.parent / "models"


def test_wall_numbering_boundary_then_obstacles_then_thin_walls():
    sc = scenario(obstacle=[{"points": [[2, 1], [3, 1], [3, 2], [2, 2]]}], wall=[{"from": [4, 0], "to": [4, 2]}])
    w = mo.site_of(sc).walls
    assert len(w) == 4 + 4 + 1
    assert w.label[0] == "boundary edge 0" and w.label[4] == "obstacle[0] edge 0" and w.label[8] == "wall[0]"
    np.testing.assert_allclose(w.start[1], [6, 0])
    np.testing.assert_allclose(w.end[3], [0, 0])  # edge i runs to points[(i+1) % n]
    np.testing.assert_allclose(w.length, [6, 4, 6, 4, 1, 1, 1, 1, 2])


def test_face_normals_point_into_room_out_of_obstacles_and_both_ways_on_thin_walls():
    sc = scenario(obstacle=[{"points": [[2, 1], [3, 1], [3, 2], [2, 2]]}], wall=[{"from": [4, 0], "to": [4, 2]}])
    f = mo.site_of(sc).faces
    n = {(int(j), s): tuple(np.round(v, 12)) for j, s, v in zip(f.wall, f.side, f.normal)}
    assert n[(0, "left")] == (0, 1)  # south wall of a CCW room faces north
    assert n[(4, "right")] == (0, -1)  # south edge of a CCW obstacle faces south
    assert n[(8, "left")] == (-1, 0) and n[(8, "right")] == (1, 0)


def test_clockwise_outline_faces_still_point_inside():
    sc = scenario(boundary=[{"points": [[0, 0], [0, 4], [6, 4], [6, 0]]}])
    f = mo.site_of(sc).faces
    assert set(f.side) == {"right"}
    centre = np.array([3.0, 2.0])
    mid = f.start + 0.5 * f.length[:, None] * f.direction
    assert np.all(np.einsum("fk,fk->f", centre - mid, f.normal) > 0)


def test_unmountable_edges_take_no_face_but_remain_walls():
    """Catches an unmountable edge dropped from the walls (it would stop blocking sight: 3 walls), a
    face or slots left on it, the flag applied to the wrong edge, and an unmountable thin wall that
    still takes its two faces or is no longer a wall."""
    sc = scenario(boundary=[{"points": [[0, 0], [6, 0], [6, 4], [0, 4]], "unmountable_edges": [1, 3]}])
    w = mo.site_of(sc).walls
    assert len(w) == 4 and list(w.mountable) == [True, False, True, False]
    assert list(mo.site_of(sc).faces.wall) == [0, 2]
    assert set(mo.site_of(sc).slots.wall) == {0, 2}
    sc2 = scenario(wall=[{"from": [3, 0], "to": [3, 2], "mountable": False}])
    w2 = mo.site_of(sc2).walls
    assert len(w2) == 5 and w2.label[4] == "wall[0]" and not w2.mountable[4]
    np.testing.assert_allclose([w2.start[4], w2.end[4]], [[3, 0], [3, 2]])
    assert list(mo.site_of(sc2).faces.wall) == [0, 1, 2, 3]


def test_slot_count_rule_and_exact_multiples():
    from markeropt.site.slots import slot_offsets

    assert len(slot_offsets(4.2, 0.1, 0.25)) == 17  # (4.2 - 0.2)/0.25 + 1 exactly
    np.testing.assert_allclose(slot_offsets(0.2, 0.1, 0.25), [0.1])  # W = 2m: one slot at W/2
    assert len(slot_offsets(0.19, 0.1, 0.25)) == 0
    o = slot_offsets(1.0, 0.1, 0.25)  # ceil(0.8/0.25) + 1 = 5 points from 0.1 to 0.9
    np.testing.assert_allclose(o, np.linspace(0.1, 0.9, 5))


def test_grid_poses_follow_spec():
    sc = scenario(poses={"grid_m": 1.0, "headings": 4, "clearance_m": 0.6})
    # x = 0.5 + i, y = 0.5 + j; 0.5 is closer than 0.6 to the walls, so 1.5..4.5 × 1.5..2.5 remain
    xs = sorted(set(mo.site_of(sc).poses.xy[:, 0]))
    ys = sorted(set(mo.site_of(sc).poses.xy[:, 1]))
    assert xs == [1.5, 2.5, 3.5, 4.5] and ys == [1.5, 2.5]
    assert len(mo.site_of(sc).poses) == 8 * 4
    np.testing.assert_allclose(sorted(set(np.round(np.degrees(mo.site_of(sc).poses.yaw), 9))), [0, 90, 180, 270])


def test_random_poses_are_seeded_and_in_free_space():
    """Exactly ``random`` poses, all distinct, at least the clearance (0.3 m) from the 6 × 4 m box's
    walls (checked here by coordinates, not with the package's own free-space mask), headings spread
    over the circle, the same for one seed and different for another. Catches a pose count off (the
    clearance rejection not refilled), clearance ignored or applied once, the seed ignored, and one
    heading for every pose."""
    a = scenario(poses={"random": 200, "seed": 3})
    b = scenario(poses={"random": 200, "seed": 3})
    c = scenario(poses={"random": 200, "seed": 4})
    P = mo.site_of(a).poses
    assert len(P) == 200 and len(np.unique(P.xy, axis=0)) == 200
    np.testing.assert_array_equal(P.xy, mo.site_of(b).poses.xy)
    np.testing.assert_array_equal(P.yaw, mo.site_of(b).poses.yaw)
    assert not np.array_equal(P.xy, mo.site_of(c).poses.xy)
    x, y = P.xy.T
    assert x.min() >= 0.3 and x.max() <= 6 - 0.3 and y.min() >= 0.3 and y.max() <= 4 - 0.3
    assert x.max() - x.min() > 4.5 and y.max() - y.min() > 2.5  # spread over the free space, not a corner
    yaw = np.mod(P.yaw, 2 * np.pi)
    assert len(np.unique(np.round(yaw, 9))) > 100 and np.histogram(yaw, bins=4, range=(0, 2 * np.pi))[0].min() > 25
    np.testing.assert_allclose(P.weight, 1.0)


def test_pose_file_with_weights(tmp_path):
    (tmp_path / "p.csv").write_text("x,y,yaw_deg,weight\n1,1,0,2\n2,2,90,1\n")
    d = json.loads(json.dumps(BOX))
    d["poses"] = {"file": "p.csv"}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(d))
    sc = mo.load_scenario(path)
    # catches rows reordered or dropped, x/y swapped, degrees read as radians, weights ignored
    np.testing.assert_allclose(mo.site_of(sc).poses.xy, [[1, 1], [2, 2]])
    np.testing.assert_allclose(mo.site_of(sc).poses.weight, [2, 1])
    np.testing.assert_allclose(mo.site_of(sc).poses.yaw, [0, math.pi / 2])
    assert mo.site_of(sc).poses.total_weight == 3


def test_interest_weights_multiply():
    sc = scenario(
        interest=[
            {"points": [[0, 0], [3, 0], [3, 4], [0, 4]], "weight": 2.0},
            {"points": [[0, 0], [6, 0], [6, 2], [0, 2]], "weight": 3.0},
        ]
    )
    xy, w = mo.site_of(sc).poses.xy, mo.site_of(sc).poses.weight
    expect = np.where(xy[:, 0] < 3, 2.0, 1.0) * np.where(xy[:, 1] < 2, 3.0, 1.0)
    np.testing.assert_allclose(w, expect)


def _everything() -> dict:
    """Room 1's file (obstacle, thin wall, ``[los]``, trajectories) with every other table a scenario
    can have, each away from its default: an unmountable edge, an unmountable thin wall, interest
    weights, zones of both kinds, marker types, random poses."""
    import tomllib

    d = tomllib.loads((MODELS / "room1.toml").read_text())
    d["boundary"][0]["unmountable_edges"] = [2]
    d["wall"].append({"from": [8.0, 8.0], "to": [8.0, 6.5], "mountable": False})
    d["interest"] = [{"points": [[0, 0], [3, 0], [3, 3], [0, 3]], "weight": 2.5}]
    d["zone"] = [{"kind": "never_fly", "points": [[9, 0], [10, 0], [10, 1], [9, 1]]},
                 {"kind": "must_cover", "name": "desk", "points": [[1, 5], [2.5, 5], [2.5, 7], [1, 7]],
                  "min_coverage": 0.4, "min_views": 2}]
    d["marker_type"] = [{"name": "ArUco", "cost": 1.0}, {"name": "big", "range_m": 6.0, "cost": 2.5}]
    d["camera"]["fov_deg"] = 80.0
    d["markers"]["height_m"] = 1.2
    d["poses"] = {"random": 300, "seed": 7, "clearance_m": 0.35}
    return d


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_save_then_load_gives_an_equal_scenario(tmp_path, suffix):
    """A scenario with every table, saved and loaded back: equal, the same derived arrays, and saving
    it again writes the same text. Catches a table or key the writer drops or the reader ignores
    (zones, marker types, interest, trajectories, unmountable edges, ``mountable = false``,
    ``[los]``: each differs from its default here, so ``==`` sees it), a float rounded on the way,
    and a writer that is not a fixed point. Room 2 too (the bundled model with the most walls)."""
    sc = scenario_from_dict(_everything())
    assert len(sc.zones) == 2 and len(sc.marker_types) == 2 and len(sc.interest) == 1 and len(sc.trajectories) == 5
    out = tmp_path / f"copy{suffix}"
    save_scenario(sc, out)
    back = mo.load_scenario(out)
    assert back == sc
    a, b = mo.site_of(sc), mo.site_of(back)
    np.testing.assert_array_equal(b.poses.xy, a.poses.xy)
    np.testing.assert_array_equal(b.poses.weight, a.poses.weight)
    np.testing.assert_array_equal(b.walls.mountable, a.walls.mountable)
    np.testing.assert_array_equal(b.slots.xy, a.slots.xy)
    again = tmp_path / f"again{suffix}"
    save_scenario(back, again)
    assert again.read_text() == out.read_text()
    room2 = mo.load_scenario(MODELS / "room2.toml")
    save_scenario(room2, tmp_path / f"room2{suffix}")
    back2 = mo.load_scenario(tmp_path / f"room2{suffix}")
    assert back2 == room2 and len(mo.site_of(back2).walls) == 24
    np.testing.assert_array_equal(mo.site_of(back2).poses.xy, mo.site_of(room2).poses.xy)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_marker_model_keys_load_and_round_trip(tmp_path, suffix):
    """``[markers] visibility`` and ``install_tolerance_m`` and ``[[marker_type]] size_m``
    (docs/reference/scenario_file.md, docs/marker_model.md): their defaults when absent, the values a
    file gives, and save → load equal with the keys written out (a type without its own side writes
    none). Catches a key the reader ignores (the scenario would equal the default one) or the writer
    drops (the loaded copy would differ), and a type's size leaking to another type."""
    plain = scenario()
    assert (plain.markers.visibility, plain.markers.install_tolerance_m, plain.markers.size_m) == ("whole", 0.01, 0.15)
    assert plain.markers.half_width() == pytest.approx(0.085)
    for markers in ({"visibility": "point", "install_tolerance_m": 0.02, "edge_margin_m": 0.05},
                    {"visibility": "whole", "install_tolerance_m": 0.0, "size_m": 0.12}):
        sc = scenario(markers=markers, marker_type=[{"name": "ArUco", "size_m": 0.1}, {"name": "whycon", "cost": 3}])
        for k, v in markers.items():
            assert getattr(sc.markers, k) == v, k
        assert [t.size_m for t in sc.marker_types] == [0.1, None]
        sizes = {n: t.markers.size_m for n, t in mo.site_of(sc).type_scenarios.items()}
        assert sizes == {"ArUco": 0.1, "whycon": sc.markers.size_m}
        out = tmp_path / f"m{suffix}"
        save_scenario(sc, out)
        back = mo.load_scenario(out)
        assert back == sc and back != plain
        data = json.loads(out.read_text()) if suffix == ".json" else __import__("tomllib").loads(out.read_text())
        assert data["markers"]["visibility"] == sc.markers.visibility
        assert data["markers"]["install_tolerance_m"] == sc.markers.install_tolerance_m
        assert [t.get("size_m") for t in data["marker_type"]] == [0.1, None]


def test_marker_model_margin_rule_holds_under_whole_only():
    """Under "whole" the edge margin must hold half the marker's side (the [markers] one and every
    type's own); under "point" the same files load (the paper's point markers hang nowhere)."""
    for markers, types in (({"edge_margin_m": 0.05}, ()), ({"size_m": 0.3}, ()),
                           ({}, ({"name": "big", "range_m": 4.0, "size_m": 0.3},))):
        sc = scenario(markers={**markers, "visibility": "point"}, marker_type=list(types))
        assert sc.markers.visibility == "point" and sc.markers.half_width() == 0.01
        with pytest.raises(mo.ScenarioError, match="less than half the marker's side"):
            scenario(markers=markers, marker_type=list(types))
    assert scenario(markers={"edge_margin_m": 0.075}).markers.edge_margin_m == 0.075  # exactly half: a whole marker fits


def test_inf_range_round_trips(tmp_path):
    sc = scenario(camera={"range_m": "inf"})
    assert math.isinf(sc.camera.range_m)
    save_scenario(sc, tmp_path / "s.toml")
    assert mo.load_scenario(tmp_path / "s.toml") == sc


# --- bad input: one message naming file, key and problem (API and CLI) ---------------------------

BAD = [
    ({"boundary": [{"points": [[0, 0], [4, 4], [4, 0], [0, 4]]}]}, "boundary[0].points", "self-intersecting"),
    ({"boundary": [{"points": [[0, 0], [2, 0], [4, 0]]}]}, "boundary[0].points", "degenerate"),
    ({"obstacle": [{"points": [[5, 3], [7, 3], [7, 5], [5, 5]]}]}, "obstacle[0].points", "outside the boundary"),
    ({"wall": [{"from": [1, 1], "to": [1, 1]}]}, "wall[0].to", "zero length"),
    ({"camera": {"fov_deg": 180}}, "camera.fov_deg", "must be in (0, 180)"),
    ({"camera": {"fov_deg": 0}}, "camera.fov_deg", "must be in (0, 180)"),
    ({"camera": {"range_m": -1}}, "camera.range_m", "must be > 0"),
    ({"markers": {"slot_spacing_m": 0}}, "markers.slot_spacing_m", "must be > 0"),
    ({"poses": {"grid_m": -0.3}}, "poses.grid_m", "must be > 0"),
    ({"poses": {"clearance_m": 3.0}}, "poses", "no pose is left after the clearance rule"),
    ({"poses": {"file": "missing.csv"}}, "poses.file", "does not exist"),
    ({"interest": [{"points": [[0, 0], [1, 0], [1, 1]], "weight": 0}]}, "interest[0].weight", "must be > 0"),
    ({"camera": {"zoom": 2}}, "camera.zoom", "unknown key"),
    ({"colour": "red"}, "colour", "unknown key"),
    ({"boundary": []}, "boundary", "exactly one boundary polygon"),
    # the marker model (docs/marker_model.md)
    ({"markers": {"visibility": "corners"}}, "markers.visibility", "must be one of 'whole', 'point', not 'corners'"),
    ({"markers": {"visibility": 1}}, "markers.visibility", "must be a string"),
    ({"markers": {"install_tolerance_m": -0.01}}, "markers.install_tolerance_m", "must be ≥ 0"),
    ({"markers": {"install_tolerance_m": 5}}, "markers.install_tolerance_m", "looks like millimetres"),
    ({"markers": {"edge_margin_m": 0.05}}, "markers.edge_margin_m", "0.05 m is less than half the marker's side (size_m = 0.15 m)"),
    ({"markers": {"size_m": 0.3}}, "markers.edge_margin_m", "use edge_margin_m >= 0.15, or visibility = 'point'"),
    ({"marker_type": [{"name": "big", "range_m": 4.0, "size_m": 0.25}]}, "marker_type[0].size_m",
     "0.1 m is less than half the marker's side (size_m = 0.25 m)"),
    ({"marker_type": [{"name": "big", "range_m": 4.0, "size_m": 0}]}, "marker_type[0].size_m", "must be > 0"),
]


@pytest.mark.parametrize("extra,key,problem", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_input_names_file_key_and_problem(tmp_path, extra, key, problem, capsys):
    d = json.loads(json.dumps(BOX))
    for k, v in extra.items():
        d[k] = {**d[k], **v} if isinstance(v, dict) and isinstance(d.get(k), dict) else v
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(mo.ScenarioError) as err:
        mo.load_scenario(path)
    assert err.value.key == key and problem in err.value.problem
    assert str(err.value).startswith(f"{path}: {key}: ")
    # the CLI: one line on stderr, exit status 2, no traceback
    assert main(["info", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"markeropt: error: {path}: {key}: {err.value.problem}"]


def test_bad_pose_weight_in_file(tmp_path):
    (tmp_path / "p.csv").write_text("x,y,yaw_deg,weight\n1,1,0,0\n")
    d = json.loads(json.dumps(BOX))
    d["poses"] = {"file": "p.csv"}
    (tmp_path / "s.json").write_text(json.dumps(d))
    with pytest.raises(mo.ScenarioError) as err:
        mo.load_scenario(tmp_path / "s.json")
    # catches the key or the line number lost, and a zero weight accepted (a pose that counts for nothing)
    assert err.value.key == "poses.file"
    assert str(err.value) == f"{tmp_path / 's.json'}: poses.file: pose file '{tmp_path / 'p.csv'}' line 2: weight must be > 0"


def test_bad_toml_syntax_and_missing_file(tmp_path, capsys):
    p = tmp_path / "x.toml"
    p.write_text("name = \n")
    with pytest.raises(mo.ScenarioError) as err:
        mo.load_scenario(p)
    # catches tomllib's error escaping (a traceback), and its position (line, column) lost
    assert err.value.key is None and err.value.problem == "not valid TOML: Invalid value (at line 1, column 8)"
    assert str(err.value) == f"{p}: not valid TOML: Invalid value (at line 1, column 8)"
    assert main(["info", str(p)]) == 2
    assert capsys.readouterr().err.strip() == f"markeropt: error: {p}: not valid TOML: Invalid value (at line 1, column 8)"
    assert main(["info", str(tmp_path / "none.toml")]) == 2
    assert capsys.readouterr().err.strip() == f"markeropt: error: {tmp_path / 'none.toml'}: file does not exist"


def test_more_markers_than_slots_is_refused(capsys, tmp_path):
    sc = scenario(markers={"slot_spacing_m": 2.0})
    n = len(mo.site_of(sc).slots)
    with pytest.raises(mo.SolverError, match=f"M = {n + 1} is larger than the number of placeable positions \\({n} slots"):
        mo.solve_placement(sc, n + 1)
    path = tmp_path / "s.json"
    d = json.loads(json.dumps(BOX))
    d["markers"] = {"slot_spacing_m": 2.0}
    path.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["-q", "solve", str(path), "-M", str(n + 1), "--time-limit", "5"]) == 2
    out, err = capsys.readouterr()
    # catches the check moved after the solve (a traceback from the solver) and a multi-line message
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith(f"markeropt: error: ") and f"M = {n + 1} is larger than the number of placeable positions ({n} slots" in lines[0]


def _segments(d: dict) -> np.ndarray:
    out = []
    for poly in d["boundary"] + d.get("obstacle", []):
        P = poly["points"]
        out += [(P[i], P[(i + 1) % len(P)]) for i in range(len(P))]
    out += [(w["from"], w["to"]) for w in d.get("wall", [])]
    return np.array(out, float)


def _distance_to_segments(X: np.ndarray, S: np.ndarray) -> np.ndarray:
    a, ab = S[:, 0], S[:, 1] - S[:, 0]
    t = np.clip(((X[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    return np.hypot(*(X[:, None, :] - (a + t[..., None] * ab)).transpose(2, 0, 1)).min(axis=1)


def _slots_on(length: float, margin: float, spacing: float) -> int:
    """docs/reference/scenario_file.md: ceil((L − 2e)/s) + 1 evenly spaced slots, none when L < 2e."""
    return 0 if length < 2 * margin - 1e-12 else math.ceil((length - 2 * margin) / spacing - 1e-9) + 1


@pytest.mark.parametrize("path", sorted(MODELS.glob("**/*.toml")), ids=lambda p: p.name)
def test_bundled_models_have_the_walls_faces_slots_and_poses_their_files_say(path):
    """Every bundled model (models/ and models/ci/), counted here from its TOML text alone: walls =
    boundary + obstacle edges + thin walls; faces = mountable boundary and obstacle edges + 2 per
    mountable thin wall; slots by the slot rule on each mountable edge's length; poses = grid
    points (spacing g from the outline's lower-left corner + g/2) inside the boundary, outside the
    obstacles and at least the clearance from every wall, times the headings (point-in-polygon with
    matplotlib, distances with numpy — not the package's code).

    Catches a wall numbered twice or lost, a face on an unmountable edge, a thin wall with one face,
    slots off by one at the margins, the pose grid shifted by half a cell, the clearance measured to
    the boundary only (not to obstacles and thin walls), headings miscounted; and a model file edited
    into another room."""
    import tomllib

    from matplotlib.path import Path as PolyPath

    d = tomllib.loads(path.read_text())
    sc = mo.load_scenario(path)
    site = mo.site_of(sc)
    b, obstacles, thin = d["boundary"][0], d.get("obstacle", []), d.get("wall", [])
    assert len(site.walls) == len(b["points"]) + sum(len(o["points"]) for o in obstacles) + len(thin)

    edges = []  # (length, faces) of each mountable edge
    for poly in [b] + obstacles:
        P, off = poly["points"], set(poly.get("unmountable_edges", []))
        if poly.get("mountable", True):
            edges += [(math.dist(P[i], P[(i + 1) % len(P)]), 1) for i in range(len(P)) if i not in off]
    edges += [(math.dist(w["from"], w["to"]), 2) for w in thin if w.get("mountable", True)]
    assert len(site.faces) == sum(k for _, k in edges)
    e, s = sc.markers.edge_margin_m, sc.markers.slot_spacing_m
    assert len(site.slots) == sum(k * _slots_on(L, e, s) for L, k in edges)

    ps = d["poses"]
    g, clearance, headings = ps["grid_m"], ps["clearance_m"], ps["headings"]
    B = np.array(b["points"], float)
    lo, hi = B.min(axis=0), B.max(axis=0)
    X = np.array([(x, y) for y in np.arange(lo[1] + g / 2, hi[1], g) for x in np.arange(lo[0] + g / 2, hi[0], g)])
    free = PolyPath(B).contains_points(X)
    for o in obstacles:
        free &= ~PolyPath(np.array(o["points"], float)).contains_points(X)
    free &= _distance_to_segments(X, _segments(d)) >= clearance - 1e-9
    assert len(site.poses) == headings * int(free.sum())
    assert len(site.poses) > 0 and len(site.slots) > 0
