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
    sc = scenario(boundary=[{"points": [[0, 0], [6, 0], [6, 4], [0, 4]], "unmountable_edges": [1, 3]}])
    assert len(mo.site_of(sc).walls) == 4 and list(mo.site_of(sc).faces.wall) == [0, 2]
    sc2 = scenario(wall=[{"from": [3, 0], "to": [3, 2], "mountable": False}])
    assert 4 not in set(mo.site_of(sc2).faces.wall)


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
    a = scenario(poses={"random": 200, "seed": 3})
    b = scenario(poses={"random": 200, "seed": 3})
    c = scenario(poses={"random": 200, "seed": 4})
    np.testing.assert_array_equal(mo.site_of(a).poses.xy, mo.site_of(b).poses.xy)
    assert not np.array_equal(mo.site_of(a).poses.xy, mo.site_of(c).poses.xy)
    from markeropt.site.poses import free_space_mask

    assert free_space_mask(a, mo.site_of(a).poses.xy, 0.3).all()


def test_pose_file_with_weights(tmp_path):
    (tmp_path / "p.csv").write_text("x,y,yaw_deg,weight\n1,1,0,2\n2,2,90,1\n")
    d = json.loads(json.dumps(BOX))
    d["poses"] = {"file": "p.csv"}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(d))
    sc = mo.load_scenario(path)
    np.testing.assert_allclose(mo.site_of(sc).poses.weight, [2, 1])
    np.testing.assert_allclose(mo.site_of(sc).poses.yaw, [0, math.pi / 2])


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


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_save_then_load_gives_an_equal_scenario(tmp_path, suffix):
    sc = mo.load_scenario(MODELS / "room2.toml")
    out = tmp_path / f"copy{suffix}"
    save_scenario(sc, out)
    back = mo.load_scenario(out)
    assert back == sc
    np.testing.assert_array_equal(mo.site_of(back).poses.xy, mo.site_of(sc).poses.xy)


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
    with pytest.raises(mo.ScenarioError, match=r"poses.file: .* line 2: weight must be > 0"):
        mo.load_scenario(tmp_path / "s.json")


def test_bad_toml_syntax_and_missing_file(tmp_path, capsys):
    p = tmp_path / "x.toml"
    p.write_text("name = \n")
    with pytest.raises(mo.ScenarioError, match="not valid TOML"):
        mo.load_scenario(p)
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
    assert main(["solve", str(path), "-M", str(n + 1)]) == 2
    assert "is larger than the number of placeable positions" in capsys.readouterr().err


def test_all_bundled_models_load():
    for p in sorted(MODELS.glob("*.toml")):
        sc = mo.load_scenario(p)
        assert len(mo.site_of(sc).poses) > 0 and len(mo.site_of(sc).slots) > 0, p.name
