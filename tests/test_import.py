"""Importers: generated DXF drawings and map_server maps import to the expected walls."""
from __future__ import annotations

import json
from pathlib import Path

import markeropt as mo
import numpy as np
import pytest

ezdxf = pytest.importorskip("ezdxf")
Image = pytest.importorskip("PIL.Image")

from markeropt import load_scenario  # noqa: E402
from markeropt.cli.main import main  # noqa: E402
from markeropt.errors import ScenarioError  # noqa: E402
from markeropt.io.importers import import_plan, read_plan  # noqa: E402
from markeropt.io.importers.rosmap import simplify_closed, trace_outlines  # noqa: E402


def _walls(sc):
    """Every wall as a rounded (start, end, mountable) tuple, in the scenario's numbering."""
    w = mo.site_of(sc).walls
    return [(tuple(np.round(w.start[j], 6)), tuple(np.round(w.end[j], 6)), bool(w.mountable[j])) for j in range(len(w))]


def _room1_dxf(path, units=4, scale=1000.0, outline_as_lines=False):
    doc = ezdxf.new(units=units)
    msp = doc.modelspace()
    for layer in ("WALLS", "WINDOWS", "NOTES"):
        doc.layers.add(layer)
    s = scale
    outline = [(0, 0), (10 * s, 0), (10 * s, 8 * s), (0, 8 * s)]
    if outline_as_lines:
        for a, b in zip(outline, outline[1:] + outline[:1]):
            msp.add_line(a, b, dxfattribs={"layer": "WALLS"})
    else:
        msp.add_lwpolyline(outline, close=True, dxfattribs={"layer": "WALLS"})
    pillar = [(2.7 * s, 4.7 * s), (3.3 * s, 4.7 * s), (3.3 * s, 5.3 * s), (2.7 * s, 5.3 * s)]
    for a, b in zip(pillar, pillar[1:] + pillar[:1]):  # a pillar drawn as four LINEs
        msp.add_line(a, b, dxfattribs={"layer": "WALLS"})
    msp.add_line((6.5 * s, 0), (6.5 * s, 4.5 * s), dxfattribs={"layer": "WALLS"})  # partition
    msp.add_polyline2d([(7 * s, 6 * s), (9 * s, 6 * s)], dxfattribs={"layer": "WALLS"})  # open POLYLINE
    msp.add_line((0, 2 * s), (0, 5 * s), dxfattribs={"layer": "WINDOWS"})  # a window on the west wall
    msp.add_line((1 * s, 7 * s), (3 * s, 7 * s), dxfattribs={"layer": "WINDOWS"})  # a free glass screen
    msp.add_line((1 * s, 1 * s), (4 * s, 1 * s), dxfattribs={"layer": "NOTES"})  # not a wall
    doc.saveas(path)


def test_dxf_imports_outline_pillar_partition_window_and_screen(tmp_path):
    _room1_dxf(tmp_path / "plan.dxf")
    sc = import_plan(tmp_path / "plan.dxf", tmp_path / "plan.toml", layers=["walls"], unmountable_layers=["WINDOWS"])
    assert _walls(sc) == [
        ((0.0, 0.0), (10.0, 0.0), True), ((10.0, 0.0), (10.0, 8.0), True), ((10.0, 8.0), (0.0, 8.0), True),
        ((0.0, 8.0), (0.0, 5.0), True), ((0.0, 5.0), (0.0, 2.0), False), ((0.0, 2.0), (0.0, 0.0), True),  # window split out
        ((2.7, 4.7), (3.3, 4.7), True), ((3.3, 4.7), (3.3, 5.3), True), ((3.3, 5.3), (2.7, 5.3), True), ((2.7, 5.3), (2.7, 4.7), True),
        ((6.5, 0.0), (6.5, 4.5), True), ((7.0, 6.0), (9.0, 6.0), True), ((1.0, 7.0), (3.0, 7.0), False),
    ]
    again = load_scenario(tmp_path / "plan.toml")  # the written file loads back equal
    assert again == sc


@pytest.mark.parametrize("units, scale", [(6, 1.0), (5, 100.0), (1, 1 / 0.0254)])
def test_dxf_units_come_from_insunits(tmp_path, units, scale):
    _room1_dxf(tmp_path / "plan.dxf", units=units, scale=scale, outline_as_lines=True)
    plan = read_plan(tmp_path / "plan.dxf", layers=["WALLS"])
    assert np.allclose(sorted(plan.boundary.points), sorted([(0, 0), (10, 0), (10, 8), (0, 8)]), atol=1e-9)
    assert np.allclose(sorted(plan.obstacles[0].points), sorted([(2.7, 4.7), (3.3, 4.7), (3.3, 5.3), (2.7, 5.3)]), atol=1e-9)


def test_dxf_bulge_is_flattened_within_tolerance(tmp_path):
    doc = ezdxf.new(units=6)
    # a 4 x 4 room whose east side bulges out as a half circle of radius 2 around (4, 2)
    doc.modelspace().add_lwpolyline([(0, 0, 0, 0, 0), (4, 0, 0, 0, 1), (4, 4, 0, 0, 0), (0, 4, 0, 0, 0)], format="xyseb", close=True)
    doc.saveas(tmp_path / "arc.dxf")
    plan = read_plan(tmp_path / "arc.dxf", arc_tolerance_m=0.005)
    pts = np.array(plan.boundary.points)
    east = pts[pts[:, 0] > 4 + 1e-9]
    assert len(east) > 10
    assert np.allclose(np.hypot(east[:, 0] - 4, east[:, 1] - 2), 2.0, atol=1e-3)  # vertices lie on the arc
    mid = 0.5 * (east[1:] + east[:-1])  # and the chords stay within the tolerance of it
    assert np.all(np.abs(np.hypot(mid[:, 0] - 4, mid[:, 1] - 2) - 2.0) <= 0.005)
    assert east[:, 0].max() == pytest.approx(6.0, abs=0.005)


def test_dxf_unitless_asks_for_units(tmp_path):
    doc = ezdxf.new(units=0)
    doc.modelspace().add_lwpolyline([(0, 0), (5000, 0), (5000, 4000), (0, 4000)], close=True)
    doc.saveas(tmp_path / "u.dxf")
    with pytest.raises(ScenarioError, match=r"u\.dxf: \$INSUNITS: the drawing is unitless"):
        read_plan(tmp_path / "u.dxf")
    plan = read_plan(tmp_path / "u.dxf", units="mm")
    assert max(p[0] for p in plan.boundary.points) == pytest.approx(5.0)


def test_dxf_without_outline_is_one_clear_error(tmp_path, capsys):
    doc = ezdxf.new(units=6)
    doc.modelspace().add_line((0, 0), (3, 0))
    doc.saveas(tmp_path / "open.dxf")
    assert main(["import", str(tmp_path / "open.dxf"), "-o", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("markeropt: error: ") and "no closed outline" in err[-1]
    assert not (tmp_path / "s.toml").exists()


def _map(tmp_path, negate=False, mode=None, origin=(-1.0, -2.0, 0.0), res=0.05):
    """A 160 x 200 map: 8.8 m x 6.8 m of free space inside walls, a 1 m square box, one speck."""
    img = np.full((160, 200), 205, np.uint8)  # unknown
    img[10:150, 10:190] = 0  # occupied wall ring
    img[12:148, 12:188] = 254  # free
    img[60:80, 60:80] = 0  # box: image rows 60..79 are y-cells 80..99 from the bottom
    img[100, 100] = 0  # a one-cell speck: under the obstacle area limit
    if negate:
        img = 255 - img
    Image.fromarray(img).save(tmp_path / "map.pgm")
    lines = ["image: map.pgm", f"resolution: {res}", f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]",
             f"negate: {int(negate)}", "occupied_thresh: 0.65", "free_thresh: 0.196"]
    if mode:
        lines.append(f"mode: {mode}")
    (tmp_path / "map.yaml").write_text("\n".join(lines) + "\n")
    return tmp_path / "map.yaml"


@pytest.mark.parametrize("negate", [False, True])
def test_rosmap_imports_boundary_and_box(tmp_path, negate):
    sc = import_plan(_map(tmp_path, negate=negate), tmp_path / "m.toml")
    assert sorted(sc.boundary.points) == [(-0.4, -1.4), (-0.4, 5.4), (8.4, -1.4), (8.4, 5.4)]
    assert len(sc.obstacles) == 1  # the speck is treated as free
    assert sorted(sc.obstacles[0].points) == [(2.0, 2.0), (2.0, 3.0), (3.0, 2.0), (3.0, 3.0)]
    assert load_scenario(tmp_path / "m.toml") == sc


def test_rosmap_origin_yaw_rotates_the_map(tmp_path):
    plan = read_plan(_map(tmp_path, origin=(1.0, 0.0, np.pi / 2)))
    # cell (i, j) of the grid is at origin + Rot(90°)·(i, j)·res
    got = np.array(sorted(plan.obstacles[0].points))
    want = np.array(sorted([(1.0 - y * 0.05, x * 0.05) for x, y in [(60, 80), (80, 80), (80, 100), (60, 100)]]))
    assert np.allclose(got, want, atol=1e-9)


def test_rosmap_simplification_honours_the_tolerance(tmp_path):
    # a free disc of radius 40 cells: the traced staircase outline simplified at 1 cell stays within 1 cell of it
    yy, xx = np.mgrid[0:100, 0:100]
    mask = (xx + 0.5 - 50) ** 2 + (yy + 0.5 - 50) ** 2 < 40**2
    raw = trace_outlines(mask)
    assert len(raw) == 1
    simp = simplify_closed(raw[0], 1.0)
    assert 8 < len(simp) < len(raw[0]) / 3
    # every raw vertex is within the tolerance of the simplified polygon's edges
    from markeropt.model.geometry import point_segment_distance

    d = np.min([point_segment_distance(raw[0], a, b) for a, b in zip(simp, np.roll(simp, -1, axis=0))], axis=0)
    assert d.max() <= 1.0 + 1e-9


def test_rosmap_cli_json_summary(tmp_path, capsys):
    _map(tmp_path)
    assert main(["-q", "import", str(tmp_path / "map.yaml"), "-o", str(tmp_path / "m.toml"), "--json", "-"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["obstacles"] == 1 and out["boundary_edges"] == 4 and out["walls"] == 8


def test_rosmap_bad_yaml_key(tmp_path, capsys):
    p = _map(tmp_path)
    p.write_text(p.read_text().replace("resolution: 0.05", "resolution: -1"))
    assert main(["import", str(p), "-o", str(tmp_path / "m.toml")]) == 2
    assert "map.yaml: resolution: must be a number > 0" in capsys.readouterr().err


def test_dxf_outline_lines_split_at_a_partition_foot_and_blocks(tmp_path):
    """An outline drawn as lines that also end where a partition meets it; a pillar as a block, twice."""
    doc = ezdxf.new(units=6)
    msp = doc.modelspace()
    for a, b in [((0, 0), (6.5, 0)), ((6.5, 0), (10, 0)), ((10, 0), (10, 8)), ((10, 8), (0, 8)), ((0, 8), (0, 0))]:
        msp.add_line(a, b)
    msp.add_line((6.5, 0), (6.5, 4.5))  # the partition starts where two outline lines end
    blk = doc.blocks.new("PILLAR")
    blk.add_lwpolyline([(0, 0), (0.6, 0), (0.6, 0.6), (0, 0.6)], close=True)  # layer 0: takes the INSERT's layer
    doc.layers.add("COLUMNS")
    msp.add_blockref("PILLAR", (2.7, 4.7), dxfattribs={"layer": "COLUMNS"})
    msp.add_blockref("PILLAR", (8.0, 6.0), dxfattribs={"layer": "COLUMNS", "xscale": 0.5, "yscale": 0.5})
    msp.add_polyline2d([(1, 1), (2, 1), (2, 2), (1, 2)], close=True)  # a closed POLYLINE obstacle
    doc.saveas(tmp_path / "t.dxf")
    plan = read_plan(tmp_path / "t.dxf")
    assert sorted(plan.boundary.points) == [(0, 0), (0, 8), (10, 0), (10, 8)]  # the collinear foot is merged away
    assert [(w.start, w.end) for w in plan.walls] == [((6.5, 0.0), (6.5, 4.5))]
    boxes = sorted(tuple(np.round(np.min(o.points, axis=0), 9)) + tuple(np.round(np.max(o.points, axis=0), 9)) for o in plan.obstacles)
    assert boxes == [(1, 1, 2, 2), (2.7, 4.7, 3.3, 5.3), (8.0, 6.0, 8.3, 6.3)]
    only = read_plan(tmp_path / "t.dxf", layers=["0"])  # the block's pillars are on COLUMNS, not 0
    assert len(only.obstacles) == 1


def test_rosmap_seed_picks_the_free_region(tmp_path):
    img = np.full((60, 100), 0, np.uint8)
    img[5:55, 5:45] = 254  # west room, 40 x 50 cells (the larger)
    img[5:35, 55:95] = 254  # east room, 40 x 30 cells
    Image.fromarray(img).save(tmp_path / "two.png")
    (tmp_path / "two.yaml").write_text("image: two.png\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
                                       "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    west = read_plan(tmp_path / "two.yaml")
    assert sorted(west.boundary.points) == [(0.5, 0.5), (0.5, 5.5), (4.5, 0.5), (4.5, 5.5)]
    east = read_plan(tmp_path / "two.yaml", seed_xy=(7.0, 4.0))
    assert sorted(east.boundary.points) == [(5.5, 2.5), (5.5, 5.5), (9.5, 2.5), (9.5, 5.5)]
    with pytest.raises(ScenarioError, match=r"--seed: \(5.0, 5.0\) is not in free space"):
        read_plan(tmp_path / "two.yaml", seed_xy=(5.0, 5.0))


def test_vectorised_touching_test_agrees_with_the_geometry_kernel():
    from markeropt.model.geometry import segments_intersect
    from markeropt.io.importers.rosmap import _touching

    rng = np.random.default_rng(7)
    P = rng.integers(0, 5, (120, 4)).astype(float)  # small integer grid: many touching and collinear cases
    Q = rng.integers(0, 5, (90, 4)).astype(float)
    got = _touching(P[:, :2], P[:, 2:], Q[:, :2], Q[:, 2:])
    ref = np.array([[segments_intersect(p[:2], p[2:], q[:2], q[2:]) for q in Q] for p in P])
    assert np.array_equal(got, ref)


def _gappy_dxf(path):
    """Two rooms joined by an open 1 m doorway, every wall stopping 3 cm short of the corner (no line
    meets another: the vector route finds no room), and a 0.5 m column."""
    doc = ezdxf.new(units=6)
    m = doc.modelspace()
    g, W, H = 0.03, 8.0, 5.0
    for a, b in [((g, 0), (W - g, 0)), ((W, g), (W, H - g)), ((W - g, H), (g, H)), ((0, H - g), (0, g)),
                 ((4.0, g), (4.0, 2.0)), ((4.0, 3.0), (4.0, H - g))]:
        m.add_line(a, b, dxfattribs={"layer": "walls"})
    m.add_lwpolyline([(1.5, 1.5), (2.0, 1.5), (2.0, 2.0), (1.5, 2.0)], close=True, dxfattribs={"layer": "walls"})
    doc.saveas(path)
    return path


def test_a_drawing_the_vector_route_cannot_close_is_read_as_a_raster(tmp_path):
    from markeropt.io.importers.dxf import read_dxf
    from markeropt.model.geometry import signed_area

    dxf = _gappy_dxf(tmp_path / "gappy.dxf")
    with pytest.raises(ScenarioError, match="no room"):
        read_dxf(dxf, route="vector")
    plan = read_dxf(dxf)  # auto: the vector route, then the raster one
    assert any("read as a raster of 5 cm cells (the vector route found no room)" in n for n in plan.notes)
    area = abs(signed_area(np.array(plan.boundary.points)))
    assert 8 * 5 - 1.0 < area < 8 * 5  # the floor, inset by at most a cell along its walls
    (column,) = plan.obstacles
    assert 0.25 <= abs(signed_area(np.array(column.points))) <= 0.6 ** 2 + 1e-9
    assert read_dxf(dxf, route="raster").boundary == plan.boundary
    sc = import_plan(dxf, tmp_path / "g.toml")  # the whole floor: both rooms, through the doorway
    xy = mo.site_of(sc).poses.positions
    assert (xy[:, 0] < 3.9).any() and (xy[:, 0] > 4.1).any()


def test_the_raster_route_agrees_with_the_vector_route_on_a_real_plan_and_hides_no_error():
    from markeropt.io.importers.dxf import read_dxf
    from markeropt.model.geometry import signed_area

    real = Path(__file__).parent / "data" / "real"
    area = lambda p: abs(signed_area(np.array(p.boundary.points))) - sum(abs(signed_area(np.array(o.points))) for o in p.obstacles)  # noqa: E731
    vec, ras = read_dxf(real / "spike_floorplan.dxf", route="vector"), read_dxf(real / "spike_floorplan.dxf", route="raster")
    assert abs(area(ras) - area(vec)) <= 0.03 * area(vec)  # 164.0 vs 160.1 m²: a cell along every wall
    with pytest.raises(ScenarioError, match="no room: .*read as a raster, the largest enclosed space holds only"):
        read_dxf(real / "woodshed_frame_plan.dxf")  # a frame plan: neither route finds a floor without --layers
