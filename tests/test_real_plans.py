"""Acceptance (issue 22): real plans written by others (tests/data/real/, sources and licences in its
README.md) import into the right room; a drawing that cannot be read gives one clear message."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ezdxf")
pytest.importorskip("yaml")

import markeropt as mo  # noqa: E402
from markeropt.cli.main import main  # noqa: E402
from markeropt.errors import ScenarioError  # noqa: E402
from markeropt.io.importers import import_plan, read_plan  # noqa: E402
from markeropt.model.geometry import signed_area  # noqa: E402

REAL = __import__("pathlib").Path(__file__).parent / "data" / "real"


def _area(plan):
    return abs(signed_area(plan.boundary.points)) - sum(abs(signed_area(o.points)) for o in plan.obstacles)


def test_autoarc_plan_takes_the_building_not_the_plot(tmp_path):
    # Checked against the drawing: the WALLS LWPOLYLINE runs (10,15)-(60,45) m, 50 x 30 m = 1500 m²; four
    # WALLS lines are the partitions (y = 31 from x 10.5 to 59.5; x = 23.25, 36.25, 49.25 from y 31 to 44.5),
    # none touching the outline; the 70 x 50 m PLOT_OUTLINE is the plot, not the building.
    sc = import_plan(REAL / "autoarc_plan.dxf", tmp_path / "a.toml")
    plan = read_plan(REAL / "autoarc_plan.dxf")
    assert _area(plan) == pytest.approx(1500.0)
    assert len(plan.walls) == 4 and len(plan.obstacles) == 0
    assert len(mo.site_of(sc).walls) == 8
    assert any("PLOT_OUTLINE" in n and "not read" in n for n in plan.notes)
    assert any(n.startswith("outline: LWPOLYLINE") for n in plan.notes)


def test_cc0_house_site_outline_and_buildings(tmp_path):
    # Checked against the drawing (unitless, in metres): the site POLYLINE's 6 vertices give 1044.40 m² by the
    # shoelace formula; a 0.60 x 36.33 m strip (21.80 m², wall material) stands inside it and touches its south
    # edge at the single corner (-1.312, -16.122); the 6 buildings inside are obstacles (114.00, 42.77, 41.45,
    # 30.93, 15.76, 8.25 m²: an L of 6 edges and five rectangles), 21 DIMENSIONs skipped.
    plan = read_plan(REAL / "cc0_house_site.dxf", units="m")
    # the outline, which passed the strip's corner twice, is split there: the site's 6 corners are the outline,
    # the strip (an obstacle may not touch the outline) its 4 sides as thin walls, with a note
    assert abs(signed_area(plan.boundary.points)) == pytest.approx(1044.40, abs=0.01)
    assert len(plan.boundary.points) == 6 and plan.boundary.source.startswith("POLYLINE #3E")
    assert sorted(round(abs(signed_area(o.points)), 2) for o in plan.obstacles) == [8.25, 15.76, 30.93, 41.45, 42.77, 114.0]
    assert len(plan.walls) == 4 and all(w.source.startswith("POLYLINE #6C") for w in plan.walls)
    assert any("single corner (-1.312, -16.122)" in n and "thin walls" in n for n in plan.notes)
    sc = import_plan(REAL / "cc0_house_site.dxf", tmp_path / "h.toml", units="m")  # no option needed
    assert abs(signed_area(sc.boundary.points)) == pytest.approx(1044.40, abs=0.01)
    assert len(mo.site_of(sc).walls) == 6 + 6 + 5 * 4 + 4  # outline, the L, five rectangles, the strip's 4 sides
    assert any("21 DIMENSION" in n for n in plan.notes)
    # with the strip taken as floor (--wall-thickness below its 0.59 m) the same walls, the strip a room
    thin = import_plan(REAL / "cc0_house_site.dxf", tmp_path / "t.toml", units="m", wall_thickness_m=0.5)
    assert len(mo.site_of(thin).walls) == len(mo.site_of(sc).walls)
    one = read_plan(REAL / "cc0_house_site.dxf", units="m", room=(-15.8, 16.0))  # a building chosen by a point
    assert abs(signed_area(one.boundary.points)) == pytest.approx(15.756, abs=1e-3)


def test_pinched_loop_split_at_repeated_corner():
    from markeropt.io.importers.dxf_outline import split_at_repeats

    assert split_at_repeats([0, 1, 2, 3, 4, 1, 5, 6]) == [[0, 1, 5, 6], [1, 2, 3, 4]]
    assert split_at_repeats([0, 1, 2, 3]) == [[0, 1, 2, 3]]


def test_spike_floorplan_one_polyline_in_metres(tmp_path):
    # Checked against the drawing with ezdxf alone: one closed LWPOLYLINE on layer 0, $INSUNITS = 6 (metres),
    # 44 vertices, none collinear with its neighbours; the shoelace formula on them gives 164.02 m²; nothing
    # else in the drawing, so 44 walls and no obstacle.
    plan = read_plan(REAL / "spike_floorplan.dxf")
    assert _area(plan) == pytest.approx(164.018, abs=1e-3)
    assert (len(plan.boundary.points), len(plan.obstacles), len(plan.walls)) == (44, 0, 0)
    sc = import_plan(REAL / "spike_floorplan.dxf", tmp_path / "s.toml")
    assert len(mo.site_of(sc).walls) == 44


def test_barcelona_pavilion_is_one_clear_message(tmp_path, capsys):
    # Mies' pavilion: free-standing two-line walls on layer Walls enclose no room (the building is open); the
    # layer Doors, unmountable by name, shuts one small room (12.64 m²) whose outline holds a third of the
    # drawing's lines: the drawing cannot be read as a room without choosing layers or a room: one error line
    # naming the doubtful loop, exit 2, no file. Without the doors (--unmountable-layers ''): no room at all.
    path = str(REAL / "barcelona_pavilion_plan.dxf")
    for extra, problem in (([], "doubtful outline: a loop of 15 segments"), (["--unmountable-layers", ""], "no room")):
        assert main(["import", path, "-o", str(tmp_path / "b.toml"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len([e for e in err if e.startswith("markeropt: error:")]) == 1 and problem in err[-1]
        assert not any(e.startswith("markeropt:") and "error" not in e for e in err)  # no ezdxf lines as markeropt: …
        assert not (tmp_path / "b.toml").exists()


@pytest.mark.parametrize("name, area, rel, n_boundary, n_obstacles", [
    # areas checked by counting the free pixels of the image (p < free_thresh) x resolution²: tb3_world 19.85 m²
    # (speckle holes count as free, DP at one cell), depot 448.70 m² of which small free islands outside the
    # largest region make up the 3 % difference, empty_room 20 x 20 m minus the 10 x 10 m box = 300 m².
    ("tb3_world", 19.85, 0.01, 49, 9),
    ("depot", 448.70, 0.04, 163, 42),
    ("empty_room", 300.0, 1e-9, 4, 1),
])
def test_ros_maps_import(tmp_path, name, area, rel, n_boundary, n_obstacles):
    plan = read_plan(REAL / f"{name}.yaml")
    assert _area(plan) == pytest.approx(area, rel=rel)
    assert (len(plan.boundary.points), len(plan.obstacles)) == (n_boundary, n_obstacles)
    import_plan(REAL / f"{name}.yaml", tmp_path / "m.toml")


def test_unknown_space_is_unmountable_by_default():
    # empty_room's free space reaches the image border (unknown beyond): its 4 boundary edges take no marker,
    # the occupied box's 4 edges do; --mount-unknown mounts on all.
    plan = read_plan(REAL / "empty_room.yaml")
    assert plan.boundary.unmountable == (0, 1, 2, 3) and plan.obstacles[0].unmountable == ()
    assert read_plan(REAL / "empty_room.yaml", mount_unknown=True).boundary.unmountable == ()


def test_kit_checks_fit_family_and_frame_name():
    from markeropt.reports.kit.aruco import get_dictionary
    from markeropt.reports.kit.maps import KitMarker, apriltag_tags_yaml, fit_problems, tf_frame_name

    def km(i, off, L):
        return KitMarker(id=i, wall=0, wall_label="w", face="left", offset_m=off, wall_length_m=L, wall_start=(0, 0),
                         wall_end=(L, 0), x=off, y=0, z=1.5, nx=0, ny=1)

    assert fit_problems([km(0, 0.10, 0.20)], 0.25, 0.02)[0].startswith("marker 0: printed 290 mm wide")
    assert "prints overlap" in fit_problems([km(0, 1.0, 3.0), km(1, 1.1, 3.0)], 0.15, 0.02)[0]
    assert fit_problems([km(0, 1.0, 3.0), km(1, 1.5, 3.0)], 0.15, 0.02) == []
    assert tf_frame_name("Lab (2nd floor)") == "Lab_2nd_floor" and tf_frame_name("3 rooms") == "m_3_rooms"
    d = get_dictionary("APRILTAG_36h10")
    assert d.apriltag_ros_family is None and get_dictionary("APRILTAG_36h11").apriltag_ros_family == "tag36h11"
    text = apriltag_tags_yaml([km(0, 1.0, 3.0)], 0.15, bundle="my lab (v2)", family=d.family())
    assert "not one apriltag_ros detects" in text and 'name: "my_lab_v2"' in text


def _ezdxf_segments(path, layers, factor=1.0, swings=()):
    """The drawing's segments on ``layers`` (metres), read with ezdxf alone: block references exploded,
    curves flattened within 1 cm, an ARC on a layer in ``swings`` (a door swing) taken as its two radii
    (start, centre, end) — the importer is not used."""
    import ezdxf
    from ezdxf import path as ezpath

    out = []

    def walk(entities, parent=None):
        for e in entities:
            layer = e.dxf.get("layer", "0")
            layer = parent if parent and layer == "0" else layer
            if e.dxftype() == "INSERT":
                walk(list(e.virtual_entities()), layer)
            elif e.dxftype() == "ARC" and layer.lower() in swings:
                p = np.array([(v.x, v.y) for v in (e.start_point, e.dxf.center, e.end_point)]) * factor
                out.extend(zip(p[:-1], p[1:]))
            elif layer.lower() in layers and e.dxftype() in ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE"):
                p = np.array([(v.x, v.y) for v in ezpath.make_path(e).flattening(0.01 / factor)]) * factor
                out.extend(zip(p[:-1], p[1:]))

    walk(ezdxf.readfile(path).modelspace())
    return np.array(out)


def _raster_faces(segs, res):
    """The closed shapes of a drawing by rasterising its segments at ``res`` metres (8-connected pixel
    lines) and labelling the 4-connected free pixels: (labels, origin, area per label, 2·area/perimeter
    per label, the outside's label)."""
    from scipy import ndimage

    lo = segs.reshape(-1, 2).min(axis=0) - 5 * res
    n = np.ceil((segs.reshape(-1, 2).max(axis=0) + 5 * res - lo) / res).astype(int) + 1
    ink = np.zeros((n[1], n[0]), bool)
    k = np.maximum(2, np.ceil(np.hypot(*(segs[:, 1] - segs[:, 0]).T) / (res / 3)).astype(int))
    t = np.concatenate([np.linspace(0, 1, m) for m in k])
    i = np.repeat(np.arange(len(segs)), k)
    ij = np.floor((segs[i, 0] + t[:, None] * (segs[i, 1] - segs[i, 0]) - lo) / res).astype(int)
    ink[ij[:, 1], ij[:, 0]] = True
    lab, m = ndimage.label(~ink)
    area = np.bincount(lab.ravel(), minlength=m + 1) * res ** 2
    sides = np.zeros(m + 1)
    for ax in (0, 1):  # pixel sides between two labels (ink is label 0) make the perimeter
        a, b = np.take(lab, range(lab.shape[ax] - 1), ax), np.take(lab, range(1, lab.shape[ax]), ax)
        d = a != b
        sides += np.bincount(a[d], minlength=m + 1) + np.bincount(b[d], minlength=m + 1)
    return lab, lo, area, 2 * area / np.maximum(sides * res, 1e-12), lab[0, 0]


def test_woodshed_two_line_frame_walls_and_door_swing(tmp_path, capsys):
    # A timber shed's wall-frame plan (xuminic/woodshed, MIT): walls drawn as two lines 90 mm apart with the
    # studs between them, all on layer 4_frame; the door a leaf LINE and a swing ARC; dimensions, grid bubbles
    # and floor boards on 4_frame_d and 3_floor_board. Checked with ezdxf alone: the long lines on 4_frame lie at
    # x = 1205, 1295, 7350, 7440 and y = 2705, 2795, 4935, 5025 mm — the room is the inner rectangle; the swing
    # (ARC about the hinge, radius 915 mm, 90°..180°) closes against the inner wall line and is wall material
    # (thinner than 0.65 m), so the room is the rectangle less the part of the quarter disc above that line.
    import ezdxf

    path = REAL / "woodshed_frame_plan.dxf"
    msp = ezdxf.readfile(path).modelspace()
    long_ = [e for e in msp.query('LINE[layer=="4_frame"]') if e.dxf.start.distance(e.dxf.end) > 2000]
    xs = sorted({round(e.dxf.start.x) for e in long_ if round(e.dxf.start.x) == round(e.dxf.end.x)})
    ys = sorted({round(e.dxf.start.y) for e in long_ if round(e.dxf.start.y) == round(e.dxf.end.y)})
    assert (xs, ys) == ([1205, 1295, 7350, 7440], [2705, 2795, 4935, 5025])
    (arc,) = msp.query("ARC")
    r, c = arc.dxf.radius / 1000, arc.dxf.center / 1000
    h = ys[1] / 1000 - c.y  # the inner wall line above the hinge
    swing = 0.5 * (r * r * np.pi / 2 - (h * np.sqrt(r * r - h * h) + r * r * np.arcsin(h / r)))
    rect = (xs[2] - xs[1]) * (ys[2] - ys[1]) / 1e6
    # the arc's chords at the importer's tolerance (1 cm), by ezdxf: those strictly between the wall line and
    # the leaf are corners; with the rectangle's 4, the leaf's 2 and the swing meeting the wall line: 14
    from ezdxf import path as ezpath

    chords = [v for v in ezpath.make_path(arc).flattening(10.0) if v.y > ys[1] and v.x < arc.dxf.center.x - 1e-6]
    plan = read_plan(path, layers=["4_frame"])  # the one option: the layer names say nothing of walls
    assert _area(plan) == pytest.approx(rect - swing, abs=0.01)  # 12.38 m²; chords cut the disc by < 0.01
    assert (len(plan.boundary.points), len(plan.obstacles), len(plan.walls)) == (4 + 3 + len(chords), 0, 0) == (14, 0, 0)
    sc = import_plan(path, tmp_path / "w.toml", layers=["4_frame"])
    assert len(mo.site_of(sc).walls) == 14
    assert main(["solve", str(tmp_path / "w.toml"), "-M", "2", "--time-limit", "20"]) == 0
    # without the option every layer is read: the floor boards cut the room into strips thinner than 0.65 m,
    # and the import says so in one line
    assert main(["import", str(path), "-o", str(tmp_path / "d.toml")]) == 2
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("markeropt: error:")]
    assert len(err) == 1 and "no room" in err[0] and "--layers" in err[0]


@pytest.mark.slow
def test_tuebingen_sand_floor_windows_and_doors_close_the_rooms(tmp_path):
    # A robot's map of a university floor (cogsys-tuebingen/cslibs_vectormaps, BSD-3-Clause), unitless in metres
    # (the one option, --units m): two-line walls with ARC ends on layer walls, the windows as INSERT blocks across
    # the gaps of the outer walls, door-opening lines on doors_marker, door leaves and swings on doors. The layers
    # windows, doors and doors_marker are taken as unmountable by name: they close the rooms but take no marker;
    # the swings are read as their two radii (the leaf and the door shut across its opening).
    path = REAL / "tuebingen_sand_floor.dxf"
    plan = read_plan(path, units="m")
    assert any("unmountable by name" in n and "doors, doors_marker, windows;" in n for n in plan.notes)
    assert any(n.startswith("59 door swing(s)") for n in plan.notes)  # 59 ARCs on doors, counted with ezdxf
    # checked by rasterising the same four layers, read with ezdxf alone, at 1 cm: the closed shapes at least
    # 0.65 m thick (2·area/perimeter) are the drawing's rooms — 45, and 2 more between 0.65/√2 and 0.65 m (the
    # pixel perimeter overstates a slanted edge by up to √2; the import finds one of them, 2.6 m² near (10.7,
    # 30.3), 0.68 m thick by its corners) — and the shapes whose pixels lie in the imported floor sum to its area
    # (1 % allows for the pixels the lines take)
    segs = _ezdxf_segments(path, {"walls", "windows", "doors_marker", "doors"}, swings={"doors"})
    lab, lo, area, thick, outside = _raster_faces(segs, 0.01)
    shapes = [k for k in range(1, len(area)) if k != outside and area[k] > 0.05]
    sure = sum(thick[k] >= 0.65 for k in shapes)
    maybe = sum(0.65 / np.sqrt(2) <= thick[k] < 0.65 for k in shapes)
    assert (sure, maybe) == (45, 2)
    (n_rooms,) = [int(n.split(" room(s) in the drawing")[0].rsplit(" ", 1)[1]) for n in plan.notes if " room(s) in the drawing" in n]
    assert sure <= n_rooms <= sure + maybe and n_rooms == 46
    yy, xx = np.nonzero(lab > 0)
    pick = np.random.default_rng(0).choice(len(yy), 200_000, replace=False)
    pts = lo + (np.c_[xx[pick], yy[pick]] + 0.5) * 0.01
    from markeropt.model.geometry import points_in_polygon

    inside = points_in_polygon(pts, plan.boundary.points)
    for o in plan.obstacles:
        inside &= ~points_in_polygon(pts, o.points)
    lab_of = lab[yy[pick], xx[pick]]
    share = np.bincount(lab_of[inside], minlength=len(area)) / np.maximum(np.bincount(lab_of, minlength=len(area)), 1)
    assert not np.any((share > 0.05) & (share < 0.95))  # every shape wholly in or out of the floor
    assert _area(plan) == pytest.approx(area[share >= 0.95].sum(), rel=0.01)  # 1049.3 m² vs 1043.3 m²
    # the windows on the outer walls are unmountable stretches of the outline; doors unmountable walls
    assert len(plan.boundary.unmountable) > 50 and any(not w.mountable for w in plan.walls)
    assert any("line end(s) stopping less than 0.01 m short" in n for n in plan.notes)
    assert any("separate areas" in n for n in plan.notes)  # the east wing, closed off by walls, is named
    sc = import_plan(path, tmp_path / "s.toml", units="m")
    assert len(mo.site_of(sc).walls) > len(plan.boundary.points)
    # the layers named explicitly still work (the door swings then not read): the floor as before, 46 rooms
    two = read_plan(path, units="m", unmountable_layers=["windows", "doors_marker"])
    assert _area(two) == pytest.approx(1093.6, abs=0.1) and any("46 room(s) in the drawing" in n for n in two.notes)
    assert not any("unmountable by name" in n for n in two.notes)
    # without the openings closed (none unmountable, or --layers choosing) the outside leaks into every room:
    # refused in one line, naming the way out
    for kw in ({"unmountable_layers": []}, {"layers": ["walls"]}):
        with pytest.raises(ScenarioError, match="doubtful outline.*--layers"):
            read_plan(path, units="m", **kw)
    with pytest.raises(ScenarioError, match="unitless"):
        read_plan(path)


def test_window_and_door_layers_unmountable_by_name(tmp_path):
    # A 6 x 4 m room whose south wall has a 1 m gap closed by a line on layer "Fenster" (German: window) and an
    # east door opening closed by a door swing on "A-DOOR": without a name rule the room would be open.
    import ezdxf

    from markeropt.io.importers.dxf_layers import layer_role

    for name in ("Fenster", "A-GLAZ", "A-GLAZ-CURT", "doors_marker", "Tür", "tuer_1", "WINDOWS", "glass", "Glas"):
        assert layer_role(name) == "unmountable", name
    for name in ("A-GLAZ-PATT", "A-DOOR-IDEN", "door_dims", "Glasfaser", "outdoor", "tures"):
        assert layer_role(name) != "unmountable", name
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    msp.add_lwpolyline([(2, 0), (6, 0), (6, 1), (6, 2)], dxfattribs={"layer": "Wand"})  # east door 2..3 m
    msp.add_lwpolyline([(6, 3), (6, 4), (0, 4), (0, 0), (1, 0)], dxfattribs={"layer": "Wand"})
    msp.add_line((1, 0), (2, 0), dxfattribs={"layer": "Fenster"})
    msp.add_line((6, 2), (5, 2), dxfattribs={"layer": "A-DOOR"})  # the leaf, open
    msp.add_arc((6, 2), 1.0, 90, 180, dxfattribs={"layer": "A-DOOR"})  # the swing: (6, 3) to (5, 2)
    doc.saveas(tmp_path / "room.dxf")
    plan = read_plan(tmp_path / "room.dxf")
    assert _area(plan) == pytest.approx(24.0)
    assert any("unmountable by name" in n and "A-DOOR, Fenster;" in n for n in plan.notes)
    lengths = [np.hypot(*np.subtract(plan.boundary.points[(k + 1) % len(plan.boundary.points)], plan.boundary.points[k]))
               for k in plan.boundary.unmountable]
    assert sorted(np.round(lengths, 6)) == [1.0, 1.0]  # the window and the shut door take no marker
    assert [(w.mountable, w.source.split(" #")[0]) for w in plan.walls] == [(False, "LINE")]  # the leaf
    with pytest.raises(ScenarioError, match="no closed outline"):
        read_plan(tmp_path / "room.dxf", unmountable_layers=[])  # none unmountable: nothing closes the gaps
    assert main(["import", str(tmp_path / "room.dxf"), "-o", str(tmp_path / "r.toml"), "--unmountable-layers", ""]) == 2
