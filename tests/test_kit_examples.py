"""The scripts in examples/ run and produce what they say (in-process, into a temporary folder).

Each example runs once per test session (:func:`_run`); the tests then check what it is for — the
numbers it prints, the files it writes read back with independent tools (``cv2.aruco`` on the
rendered PDF, ``pypdf``, PIL, the SVG text), and values derived by hand from the example's own input.
"""
from __future__ import annotations

import contextlib
import io
import math
import re
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: what each example must leave in its output folder
OUTPUTS = {
    "quickstart.py": [],
    "import_dxf.py": ["plan.dxf", "plan.toml"],
    "import_rosmap.py": ["map.yaml", "map.pgm", "map.toml"],
    "marker_kit.py": ["kit/markers.pdf", "kit/map.txt", "kit/tags.yaml", "kit/installation.csv", "kit/plan.png"],
    "choosing_m.py": ["curve.png"],
    "paper_figures.py": ["fig6.png", "fig6.svg", "layout.png"],
}


#: what each example is for, in its printed output (the numbers its scenario gives): a regex per line
PURPOSE = {
    # the MILP proves the optimum and greedy gives no bound. Under the default whole-marker model
    # (docs/marker_model.md) box4x3's M = 2 optimum over continuous positions is 52.083 % (100 of 192
    # poses), the certified slot layout 51.042 % (98), measured by running examples/quickstart.py; the
    # paper's point model gave 56.25 % over the slots
    "quickstart.py": [r"box4x3: 192 poses, 60 slots on 4 mountable faces", r"M = 2: optimal over continuous positions",
                      r"coverage 52\.083 %  bound 52\.083 %", r"slot layout 51\.042 %, slot bound 51\.042 % \(optimal\)",
                      r"greedy on room1, M = 10: heuristic \(no bound\)"],
    # the answer the example exists to give: the smallest M reaching the target
    "choosing_m.py": [r"smallest M reaching 50 %: 7\b"],
    # the map's free room and cabinet in metres (see test_rosmap_example_imports_the_room_and_cabinet_in_metres)
    "import_rosmap.py": [r"boundary: \(\(-1\.5, -0\.5\), \(5\.5, -0\.5\), \(5\.5, 4\.5\), \(-1\.5, 4\.5\)\)",
                         r"obstacles: \[\(\(1\.0, 2\.5\), \(2\.0, 2\.5\), \(2\.0, 3\.0\), \(1\.0, 3\.0\)\)\]",
                         r"4688 poses, 116 slots"],
    "marker_kit.py": [r"^6 markers, coverage \d+\.\d %$", r"pdf +\S+markers\.pdf"],
    # the brute-force best slot of test_paper_figures_best_single_marker_is_the_brute_force_one
    "paper_figures.py": [r"best single marker: wall 2, offset 4\.75 m, covers 13\.07 %"],
}

_RUNS: dict = {}


def _run(name: str, tmp_path_factory):
    """Run ``examples/name`` once (argv = [name, a fresh folder]); return (its globals, its stdout, the folder)."""
    if name not in _RUNS:
        folder = tmp_path_factory.mktemp(name.removesuffix(".py"))
        old, sys.argv = sys.argv, [name, str(folder)]
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(buf):
                g = runpy.run_path(str(EXAMPLES / name), run_name="__main__")
        finally:
            sys.argv = old
        _RUNS[name] = (g, buf.getvalue(), folder)
    return _RUNS[name]


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(OUTPUTS)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_example_runs(name, tmp_path_factory):
    _, out, folder = _run(name, tmp_path_factory)
    for rel in OUTPUTS[name]:
        assert (folder / rel).is_file(), rel
    assert out.strip()
    # not only "it ran": the lines that say what the example shows. Catches, e.g., quickstart's
    # MILP losing its certificate (status time_limit), or choosing_m answering a different M.
    for pattern in PURPOSE.get(name, []):
        assert re.search(pattern, out, re.M), (pattern, out)


def test_imported_dxf_example_has_the_window_unmountable(tmp_path_factory):
    _, _, folder = _run("import_dxf.py", tmp_path_factory)
    sc = mo.load_scenario(folder / "plan.toml")
    bad = [j for j in range(len(mo.site_of(sc).walls)) if not mo.site_of(sc).walls.mountable[j]]
    assert len(bad) == 1 and sorted(map(tuple, [mo.site_of(sc).walls.start[bad[0]], mo.site_of(sc).walls.end[bad[0]]])) == [(0.0, 1.5), (0.0, 4.5)]


# --- import_rosmap: the map's pixels, in metres --------------------------------------------------------

def _corners(points) -> set:
    return {(round(float(x), 9), round(float(y), 9)) for x, y in points}


def test_rosmap_example_imports_the_room_and_cabinet_in_metres(tmp_path_factory):
    """The example's 160 × 120 map at 5 cm, origin (−2, −1): free cells 10:150 × 10:110, cabinet
    columns 60:80, rows 40:50. Row r spans y = −1 + (120 − r)·0.05 (map_server: row 0 is the top), so
    the room is x −1.5..5.5, y −0.5..4.5 and the cabinet x 1..2, y 2.5..3 — derived here from the pixels.

    Catches: the image rows not flipped (the cabinet lands at y 1.0..1.5; the room is symmetric in y
    and would not show it), the origin or resolution ignored (every corner moves or scales), the
    cabinet dropped (the 1 m × 0.5 m hole is well above ``--min-obstacle``'s 4 cells), the outline
    left as a staircase or Douglas–Peucker dropping a corner (not exactly 4 corners), and the file
    written differing from the scenario returned."""
    g, _, folder = _run("import_rosmap.py", tmp_path_factory)
    res, (ox, oy), rows = 0.05, (-2.0, -1.0), 120

    def x(col):
        return ox + col * res

    def y(row):
        return oy + (rows - row) * res

    sc = mo.load_scenario(folder / "map.toml")
    assert sc == g["sc"]  # the file on disk is the scenario the importer returned
    assert len(sc.boundary.points) == 4
    assert _corners(sc.boundary.points) == _corners([(x(10), y(110)), (x(150), y(110)), (x(150), y(10)), (x(10), y(10))])
    assert len(sc.obstacles) == 1 and len(sc.obstacles[0].points) == 4
    assert _corners(sc.obstacles[0].points) == _corners([(x(60), y(50)), (x(80), y(50)), (x(80), y(40)), (x(60), y(40))])
    assert sc.thin_walls == ()
    walls = mo.site_of(sc).walls
    assert len(walls) == 8 and bool(np.all(walls.mountable))
    assert sorted(np.round(walls.length, 9)) == [0.5, 0.5, 1.0, 1.0, 5.0, 5.0, 7.0, 7.0]


def test_rosmap_example_slots_and_poses_follow_the_default_rules(tmp_path_factory):
    """116 slots and 4688 poses, counted here from the rules of docs/reference/scenario_file.md with
    the importer's defaults (slot spacing 0.25 m, edge margin 0.1 m; grid 0.3 m from the outline's
    corner, clearance 0.3 m, 16 headings). Catches a default changed in the importer (another grid,
    spacing or clearance) and a room of the wrong size (every count moves)."""
    g, _, _ = _run("import_rosmap.py", tmp_path_factory)
    sc = g["sc"]
    e, s = 0.1, 0.25
    slots = sum(math.ceil((L - 2 * e) / s - 1e-9) + 1 for L in [7.0, 5.0, 7.0, 5.0, 1.0, 0.5, 1.0, 0.5])
    assert slots == 116 and len(mo.site_of(sc).slots) == slots
    grid, clear = 0.3, 0.3
    xs = -1.5 + grid / 2 + grid * np.arange(int(7.0 / grid) + 1)
    ys = -0.5 + grid / 2 + grid * np.arange(int(5.0 / grid) + 1)
    X, Y = (a.ravel() for a in np.meshgrid(xs, ys))
    inside = (X >= -1.5 + clear) & (X <= 5.5 - clear) & (Y >= -0.5 + clear) & (Y <= 4.5 - clear)
    d = np.hypot(np.maximum(np.maximum(1.0 - X, X - 2.0), 0), np.maximum(np.maximum(2.5 - Y, Y - 3.0), 0))  # to the cabinet
    positions = int(np.sum(inside & (d >= clear)))
    assert positions == 293 and len(mo.site_of(sc).poses) == 16 * positions


# --- marker_kit: what is printed decodes to the layout -------------------------------------------------

def test_marker_kit_example_pdf_pages_decode_to_the_layout_at_true_scale(tmp_path_factory):
    """One A4 page per marker of the layout (6), each decoding with ``cv2.aruco`` to its id 0..5, with a
    150 mm black square at 200 dpi; each ``png/marker_<id>.png`` decodes to its id too. Catches a page
    lost or duplicated, ids shifted (``first_id``), the wrong dictionary's bits, and the PDF not at
    true scale (points taken for millimetres, a ``bbox_inches`` crop)."""
    cv2 = pytest.importorskip("cv2")
    pypdf = pytest.importorskip("pypdf")
    pdfium = pytest.importorskip("pypdfium2")
    from PIL import Image

    g, _, folder = _run("marker_kit.py", tmp_path_factory)
    n = len(g["res"].markers)
    assert n == 6
    pdf = folder / "kit" / "markers.pdf"
    pages = pypdf.PdfReader(pdf).pages
    assert len(pages) == n
    for page in pages:
        assert (float(page.mediabox.width) * 25.4 / 72, float(page.mediabox.height) * 25.4 / 72) == pytest.approx((210, 297), abs=0.01)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), cv2.aruco.DetectorParameters())
    dpi = 200
    doc = pdfium.PdfDocument(str(pdf))
    try:
        for k, page in enumerate(doc):
            img = np.array(page.render(scale=dpi / 72).to_pil().convert("L"))
            corners, ids, _ = detector.detectMarkers(img)
            assert ids is not None and ids.ravel().tolist() == [k]
            c = corners[0].reshape(4, 2)
            assert np.hypot(*(np.roll(c, -1, axis=0) - c).T) / dpi * 25.4 == pytest.approx([150.0] * 4, abs=0.5)
    finally:
        doc.close()
    for k in range(n):
        with Image.open(folder / "kit" / "png" / f"marker_{k}.png") as im:
            _, ids, _ = detector.detectMarkers(np.array(im.convert("L")))
        assert ids is not None and ids.ravel().tolist() == [k]


def test_marker_kit_example_maps_place_each_id_at_its_marker(tmp_path_factory):
    """``map.txt`` (fiducial_slam: ``id x y z rx ry rz variance numObs``, degrees, R = Rz·Ry·Rx) has one
    line per marker of the solved layout: its x, y, room 1's mounting height 1.5 m, and a rotation
    whose z axis (out of the print) is the marker's normal and whose y axis is up — rebuilt here from
    the angles; ``installation.csv``'s ``facing_deg`` is atan2(ny, nx). The printed coverage is the
    layout's. Catches x/y swapped, the height not the scenario's, a yaw off by 90°/180° (a marker
    mounted facing the wall), rows out of order against the ids, and the kit reporting another coverage."""
    import csv

    g, out, folder = _run("marker_kit.py", tmp_path_factory)
    markers = g["res"].markers
    lines = (folder / "kit" / "map.txt").read_text().splitlines()
    assert len(lines) == len(markers) == 6

    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
                "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]

    for k, (line, m) in enumerate(zip(lines, markers)):
        f = line.split()
        assert len(f) == 9 and int(f[0]) == k and f[7:] == ["0.000000", "1"]
        assert [float(v) for v in f[1:4]] == pytest.approx([m.x, m.y, 1.5], abs=1e-6)
        rx, ry, rz = (math.radians(float(v)) for v in f[4:7])
        R = rot("z", rz) @ rot("y", ry) @ rot("x", rx)
        assert R[:, 2] == pytest.approx([m.nx, m.ny, 0.0], abs=1e-6)
        assert R[:, 1] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)
    with open(folder / "kit" / "installation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["id"]) for r in rows] == list(range(6))
    for r, m in zip(rows, markers):
        assert (float(r["x"]), float(r["y"]), float(r["height_m"])) == pytest.approx((m.x, m.y, 1.5), abs=1e-4)
        assert float(r["facing_deg"]) == pytest.approx(math.degrees(math.atan2(m.ny, m.nx)) % 360, abs=1e-6)
        assert (int(r["wall"]), r["face"]) == (m.wall, m.face)
    assert f"6 markers, coverage {100 * g['res'].coverage:.1f} %" in out


# --- paper_figures: the figure shows the right slot, at the right size ---------------------------------

def test_paper_figures_best_single_marker_is_the_brute_force_one(tmp_path_factory):
    """The best single slot the example prints (and Fig. 6 stars) is the argmax of the literal point
    test :func:`mo.sees` over every slot and every pose of room 1 (not the kernel the landscape uses),
    and its coverage is that slot's share of the pose weight. The example loads room 1 under the
    paper's point model (``mo.paper_model``), the model ``mo.sees`` decides. Catches the landscape's argmin/off-by-one
    slot, coverage normalised by the wrong total (counts instead of weights), a kernel that disagrees
    with the literal rule at the best slot. (≈ 2 s: 11664 poses × 198 slots.)"""
    g, _, _ = _run("paper_figures.py", tmp_path_factory)
    sc, ls = g["sc"], g["ls"]
    assert sc == mo.paper_model(mo.load_scenario(EXAMPLES.parent / "models" / "room1.toml"))
    site = mo.site_of(sc)
    s, w = site.slots, site.poses.weight
    share = (mo.sees(sc, s.xy, s.normal, s.wall) * w[:, None]).sum(axis=0) / w.sum()
    best = int(np.argmax(share))
    assert share[best] - np.sort(share)[-2] > 5e-4  # a clear winner, so the argmax is stable
    assert ls.best == best and (int(s.wall[best]), round(float(s.offset[best]), 3)) == (2, 4.755)
    assert ls.coverage[best] == pytest.approx(share[best], abs=1e-12)
    np.testing.assert_allclose(ls.coverage, share, atol=1e-12)


def test_paper_figures_files_have_the_figure_size_and_panels(tmp_path_factory):
    """``fig6.png`` is 10 × 8.8 in at 150 dpi (1500 × 1320 px, the figure's own size: no tight crop),
    ``fig6.svg`` the same 720 × 633.6 pt with three axes (the plan, its colour bar, coverage along the
    walls) and the star's slot in its title; ``layout.png`` 1200 × 960 px. Catches a panel lost (one
    axes), the SVG written as PNG or empty, the dpi changed, and a title naming another slot than the
    one printed."""
    from PIL import Image

    _, _, folder = _run("paper_figures.py", tmp_path_factory)
    with Image.open(folder / "fig6.png") as im:
        assert im.format == "PNG" and im.size == (1500, 1320)
        assert im.info["dpi"][0] == pytest.approx(150, abs=0.05)
    with Image.open(folder / "layout.png") as im:
        assert im.format == "PNG" and im.size == (1200, 960)
    svg = (folder / "fig6.svg").read_text()
    assert re.search(r'<svg[^>]* width="720pt" height="633\.6pt"', svg)
    assert sorted(set(re.findall(r'<g id="(axes_\d+)"', svg))) == ["axes_1", "axes_2", "axes_3"]
    assert "best slot (star): wall 2, offset 4.75 m, 13.1 % of the poses" in svg
    assert "position along the mountable wall faces" in svg and "poses covered by one marker at this slot [%]" in svg
