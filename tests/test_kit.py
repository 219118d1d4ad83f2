"""The marker kit: true-scale PDF pages that decode to their ids, and robot maps with the right poses."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
pypdf = pytest.importorskip("pypdf")
pdfium = pytest.importorskip("pypdfium2")
yaml = pytest.importorskip("yaml")

from markeropt import load_scenario  # noqa: E402
from markeropt.cli.main import main  # noqa: E402
from markeropt.errors import MarkeroptError  # noqa: E402
from markeropt.reports.kit import make_kit  # noqa: E402
from markeropt.reports.kit.maps import marker_rotation, rotation_to_quaternion, rotation_to_rpy  # noqa: E402

MM_PER_PT = 25.4 / 72

SCENARIO = """
name = "box"
[camera]
range_m = 4.0
[markers]
height_m = 1.25
[poses]
grid_m = 0.5
headings = 4
[[boundary]]
points = [[0, 0], [5, 0], [5, 4], [0, 4]]
[[wall]]
from = [2.5, 0.0]
to = [2.5, 2.0]
"""

#: (wall, face, offset) and the expected centre (x, y) and facing normal of each marker
LAYOUT = [
    ((0, "left", 1.0), (1.0, 0.0), (0.0, 1.0)),  # south wall, faces north
    ((1, "left", 2.0), (5.0, 2.0), (-1.0, 0.0)),  # east wall, faces west
    ((3, "left", 0.5), (0.0, 3.5), (1.0, 0.0)),  # west wall (runs from (0,4) to (0,0)), faces east
    ((4, "right", 1.5), (2.5, 1.5), (1.0, 0.0)),  # partition, right face: faces east
]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    p = tmp_path_factory.mktemp("kit") / "box.toml"
    p.write_text(SCENARIO)
    return load_scenario(p)


def _layout():
    return [{"wall": w, "face": f, "offset_m": o} for (w, f, o), _, _ in LAYOUT]


def _rpy_matrix(r, p, y):
    """R = Rz(y)·Ry(p)·Rx(r), tf2's setRPY."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _quat_matrix(w, x, y, z):
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


@pytest.fixture(scope="module")
def kit(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "kit"
    return make_kit(scenario, _layout(), out, dictionary="4X4_50", size_m=0.12, quiet_zone_m=0.015, first_id=7)


def test_pdf_has_one_true_scale_a4_page_per_marker(kit):
    reader = pypdf.PdfReader(kit.files["pdf"])
    assert len(reader.pages) == len(LAYOUT)
    for page in reader.pages:
        w, h = float(page.mediabox.width) * MM_PER_PT, float(page.mediabox.height) * MM_PER_PT
        assert (w, h) == pytest.approx((210.0, 297.0), abs=0.01)


def test_pdf_pages_decode_to_their_ids_at_the_printed_size(kit):
    dpi = 200
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), cv2.aruco.DetectorParameters())
    doc = pdfium.PdfDocument(str(kit.files["pdf"]))
    for k, page in enumerate(doc):
        img = np.array(page.render(scale=dpi / 72).to_pil().convert("L"))
        corners, ids, _ = detector.detectMarkers(img)
        assert ids is not None and ids.ravel().tolist() == [7 + k]
        c = corners[0].reshape(4, 2)
        sides_mm = np.hypot(*(np.roll(c, -1, axis=0) - c).T) / dpi * 25.4
        assert sides_mm == pytest.approx([120.0] * 4, abs=0.5)  # one pixel at 200 dpi is 0.127 mm
    doc.close()


def test_png_images_decode_and_carry_their_print_resolution(kit):
    from PIL import Image

    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), cv2.aruco.DetectorParameters())
    for k in range(len(LAYOUT)):
        with Image.open(kit.files["png"] / f"marker_{7 + k}.png") as im:
            dpi = im.info["dpi"][0]
            a = np.array(im)
        _, ids, _ = detector.detectMarkers(a)
        assert ids.ravel().tolist() == [7 + k]
        assert (a.shape[0] / dpi * 25.4) == pytest.approx(120.0 + 2 * 15.0, abs=0.5)  # marker + quiet zone


def test_fiducial_slam_map_txt_has_the_expected_poses(kit):
    lines = kit.files["map_txt"].read_text().splitlines()
    assert len(lines) == len(LAYOUT)
    for line, ((_, _, _), (x, y), (nx, ny)), k in zip(lines, LAYOUT, range(len(LAYOUT))):
        f = line.split()
        assert len(f) == 9 and int(f[0]) == 7 + k and int(f[8]) == 1 and float(f[7]) == 0.0
        assert [float(v) for v in f[1:4]] == pytest.approx([x, y, 1.25], abs=1e-6)
        R = _rpy_matrix(*(math.radians(float(v)) for v in f[4:7]))
        assert R[:, 2] == pytest.approx([nx, ny, 0.0], abs=1e-6)  # z out of the face, into the room
        assert R[:, 1] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)  # y up


def test_apriltag_tags_yaml_has_standalone_tags_and_a_bundle_with_the_poses(kit):
    doc = yaml.safe_load(kit.files["tags_yaml"].read_text())
    tags = doc["standalone_tags"]
    assert [t["id"] for t in tags] == [7, 8, 9, 10] and all(t["size"] == pytest.approx(0.12) for t in tags)
    layout = doc["tag_bundles"][0]["layout"]
    for t, (_, (x, y), (nx, ny)) in zip(layout, LAYOUT):
        assert (t["x"], t["y"], t["z"]) == pytest.approx((x, y, 1.25), abs=1e-6)
        R = _quat_matrix(t["qw"], t["qx"], t["qy"], t["qz"])
        assert R[:, 2] == pytest.approx([nx, ny, 0.0], abs=1e-6)
        assert R[:, 1] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)


def test_installation_table_and_json(kit):
    rows = list(csv.DictReader(kit.files["csv"].open()))
    assert [int(r["id"]) for r in rows] == [7, 8, 9, 10]
    assert [float(r["offset_m"]) for r in rows] == [1.0, 2.0, 0.5, 1.5]
    assert [r["facing"] for r in rows] == ["north", "west", "east", "east"]
    assert float(rows[2]["from_end_m"]) == pytest.approx(3.5)
    md = kit.files["markdown"].read_text()
    assert sum(line.startswith("|") for line in md.splitlines()) == 2 + len(LAYOUT)  # header, rule, rows
    data = json.loads(kit.files["json"].read_text())
    assert data["coverage"] == pytest.approx(kit.coverage) and 0 < kit.coverage <= 1
    assert [m["id"] for m in data["markers"]] == [7, 8, 9, 10]


@pytest.mark.parametrize("nx, ny", [(1, 0), (0, 1), (-1, 0), (0, -1), (0.6, 0.8), (-0.28, -0.96)])
def test_rotation_conversions_round_trip(nx, ny):
    R = marker_rotation(nx, ny)
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(_rpy_matrix(*rotation_to_rpy(R)), R)
    assert np.allclose(_quat_matrix(*rotation_to_quaternion(R)), R)


def test_fit_page_is_just_large_enough(scenario, tmp_path):
    k = make_kit(scenario, _layout()[:1], tmp_path / "k", size_m=0.30, quiet_zone_m=0.03, page="fit")
    page = pypdf.PdfReader(k.files["pdf"]).pages[0]
    assert float(page.mediabox.width) * MM_PER_PT == pytest.approx(360.0 + 20.0, abs=0.01)


def test_ids_beyond_the_dictionary_are_refused(scenario, tmp_path):
    with pytest.raises(MarkeroptError, match="marker id 50 is not in DICT_4X4_50"):
        make_kit(scenario, _layout(), tmp_path / "k", first_id=47)
    assert not (tmp_path / "k").exists()  # refused before anything was written


def test_cli_kit_and_errors(scenario, tmp_path, capsys):
    layout = tmp_path / "layout.json"
    layout.write_text(json.dumps({"markers": _layout()}))
    sc = str(scenario.source)
    assert main(["-q", "kit", sc, str(layout), "-o", str(tmp_path / "kit"), "--json", "-", "--dictionary", "6x6_250"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["markers"] == 4 and out["dictionary"] == "DICT_6X6_250"
    assert main(["kit", sc, str(layout), "-o", str(tmp_path / "k2"), "--size-mm", "400"]) == 2
    assert "more than an A4 page" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"markers": [{"wall": 99, "face": "left", "offset_m": 1.0}]}))
    assert main(["kit", sc, str(bad), "-o", str(tmp_path / "k3")]) == 2
    assert "bad.json: markers[0].wall: wall 99 does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("name, cv_name", [("APRILTAG_36h11", "DICT_APRILTAG_36h11"), ("dict_6x6_250", "DICT_6X6_250")])
def test_other_dictionaries_decode_from_the_pdf(scenario, tmp_path, name, cv_name):
    k = make_kit(scenario, _layout()[:2], tmp_path / "k", dictionary=name, size_m=0.10, quiet_zone_m=0.02, first_id=30)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, cv_name)), cv2.aruco.DetectorParameters())
    doc = pdfium.PdfDocument(str(k.files["pdf"]))
    found = []
    for page in doc:
        _, ids, _ = detector.detectMarkers(np.array(page.render(scale=150 / 72).to_pil().convert("L")))
        found += ids.ravel().tolist()
    doc.close()
    assert found == [30, 31]
    header = k.files["tags_yaml"].read_text().splitlines()[1]
    assert ("tag36h11" in header) == name.startswith("APRILTAG")


def test_progress_on_stderr_and_quiet_silences_it(scenario, tmp_path, capsys):
    layout = tmp_path / "layout.json"
    layout.write_text(json.dumps({"markers": _layout()}))
    assert main(["kit", str(scenario.source), str(layout), "-o", str(tmp_path / "a")]) == 0
    out, err = capsys.readouterr()
    assert "writing marker pages" in err and "4 markers" in out
    assert main(["-q", "kit", str(scenario.source), str(layout), "-o", str(tmp_path / "b")]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "4 markers" in out
