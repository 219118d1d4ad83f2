"""Figures 6-9: the single-marker landscape, coverage vs M and the layout figure, as PNG and SVG."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import markeropt as mo
import numpy as np
import pytest
from PIL import Image

from markeropt import evaluate_coverage, load_scenario, solve_placement
from markeropt.cli.main import main
from markeropt.reports.figures import figure_curve, figure_landscape, single_marker_landscape

SCENARIO = """
name = "ell"
[camera]
range_m = 3.0
[poses]
grid_m = 0.5
headings = 6
[[boundary]]
points = [[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]]
[[wall]]
from = [1.0, 0.0]
to = [1.0, 1.0]
"""


@pytest.fixture(scope="module")
def sc(tmp_path_factory):
    p = tmp_path_factory.mktemp("fig") / "ell.toml"
    p.write_text(SCENARIO)
    return load_scenario(p)


def test_landscape_is_the_coverage_of_one_marker_at_each_slot(sc):
    ls = single_marker_landscape(sc)
    s = mo.site_of(sc).slots
    brute = [evaluate_coverage(sc, [(int(f), float(o))]) for f, o in zip(s.face, s.offset)]
    assert ls.coverage == pytest.approx(brute, abs=1e-12)
    # the best slot is the exact slot optimum for M = 1 (the MILP proves it); the polished default
    # moves it to the best point of any face, never below it
    res = solve_placement(sc, 1)
    assert res.status == "optimal" and res.info["slot_coverage"] == pytest.approx(ls.coverage[ls.best], abs=1e-9)
    assert res.coverage >= ls.coverage[ls.best] - 1e-12
    # unrolled positions increase within each face and faces follow each other
    for f in range(len(mo.site_of(sc).faces)):
        lo, hi = s.face_ptr[f], s.face_ptr[f + 1]
        assert np.all(np.diff(ls.along[lo:hi]) > 0)
        assert ls.face_start[f] <= ls.along[lo] and ls.along[hi - 1] <= ls.face_start[f + 1]


@pytest.mark.parametrize("model, best", [("paper", (32, 33)), ("whole", (31, 31))])
def test_landscape_finer_spacing_refines_without_changing_coverage_at_shared_offsets(sc, model, best):
    """At the 16 positions both spacings share, the coverage is the same (exactly: the same poses see
    the same marker); the maxima are what this scenario gives (114 poses of weight 1): 32/114 and
    33/114 under the paper's point model (``mo.paper_model``), 31/114 at both spacings under the
    default whole-marker model (measured with single_marker_landscape; the 17 cm marker keeps no finer
    peak). Catches: the finer landscape computed on a different pose set or face order (shared values
    differ), ``spacing_m`` ignored (no finer maximum, point model), the landscape drawn under another
    marker model than the scenario's, and the old ``max ≥ max`` that passed when every shared value changed."""
    sc = mo.paper_model(sc) if model == "paper" else sc
    assert sc.markers.visibility == ("point" if model == "paper" else "whole")
    coarse = single_marker_landscape(sc)
    fine = single_marker_landscape(sc, spacing_m=sc.markers.slot_spacing_m / 2)
    assert fine.scenario.markers.visibility == sc.markers.visibility
    assert len(fine.coverage) > len(coarse.coverage)
    i, j = np.nonzero(np.abs(coarse.along[:, None] - fine.along[None, :]) < 1e-9)
    assert len(i) == 16  # the faces' ends and the positions where both grids meet
    assert np.array_equal(coarse.coverage[i], fine.coverage[j])
    assert coarse.coverage.max() == pytest.approx(best[0] / 114, abs=1e-12)
    assert fine.coverage.max() == pytest.approx(best[1] / 114, abs=1e-12)


def test_figures_are_labelled(sc):
    fig = figure_landscape(sc)
    top, bottom = fig.axes[0], fig.axes[-1]
    assert "M = 1" in top.get_title() and top.get_xlabel() == "x [m]"
    assert "[m]" in bottom.get_xlabel() and "[%]" in bottom.get_ylabel()
    assert bottom.get_legend() is not None
    rows = [solve_placement(sc, M, method="greedy").to_dict() for M in (1, 2, 3)]
    fig = figure_curve(sc.name, rows, target=0.8)
    ax = fig.axes[0]
    assert ax.get_legend() is not None and "coverage" in ax.get_ylabel() and "[%]" in ax.get_ylabel()
    assert fig.axes[1].get_xlabel() == "number of markers M"
    # the plotted curve is the solved coverage
    xs, ys = ax.lines[0].get_data()
    assert list(xs) == [1, 2, 3] and list(ys) == pytest.approx([100 * r["coverage"] for r in rows])
    # greedy layouts are not proven: the legend must not claim they are
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["layout found (greedy), not proven", "target 80 %"]


def _check_png_svg(base):
    with Image.open(base.with_suffix(".png")) as im:
        assert im.size[0] > 600 and im.size[1] > 400
    root = ET.parse(base.with_suffix(".svg")).getroot()
    assert root.tag.endswith("svg")


def test_cli_fig6_landscape_png_and_svg(sc, tmp_path, capsys):
    base = tmp_path / "fig6"
    assert main(["-q", "figure", "fig6", str(sc.source), "-o", str(base), "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    _check_png_svg(base)
    # independent of single_marker_landscape (which the command calls): the point each JSON row names,
    # evaluated by evaluate_coverage; and the maximum this scenario gives under the file's (default,
    # whole-marker) model: 31 of 114 poses, measured (32 under the paper's point model, below)
    # Catches: the command reporting another slot's coverage as "best", or rows off by one slot.
    faces = mo.site_of(sc).faces
    assert data["best"]["coverage"] == pytest.approx(31 / 114, abs=1e-12)
    assert data["best"]["coverage"] == max(r["coverage"] for r in data["slots"])
    assert len(data["slots"]) == len(mo.site_of(sc).slots)
    # (a row names its wall but not its face: a thin wall's two faces share (wall, offset), so the row
    # must match one of them)
    for r in data["slots"][::5] + [data["best"]]:
        got = [evaluate_coverage(sc, [(int(f), r["offset_m"])]) for f in np.flatnonzero(faces.wall == r["wall"])]
        assert min(abs(g - r["coverage"]) for g in got) < 1e-12, (r, got)


def test_cli_fig6_draws_the_files_marker_model(tmp_path, capsys):
    """The same room with the paper's point model set in the file (``[markers] visibility = "point"``,
    ``install_tolerance_m = 0``): the command's best slot is the paper model's 32 of 114 poses, the
    point test ``mo.sees`` at that slot. Catches the command drawing one model whatever the file says."""
    p = tmp_path / "ell_point.toml"
    p.write_text(SCENARIO + '[markers]\nvisibility = "point"\ninstall_tolerance_m = 0\n')
    sc = load_scenario(p)
    assert main(["-q", "figure", "fig6", str(p), "-o", str(tmp_path / "fig6.svg"), "--json", "-"]) == 0
    best = json.loads(capsys.readouterr().out)["best"]
    assert best["coverage"] == pytest.approx(32 / 114, abs=1e-12)
    faces = mo.site_of(sc).faces
    seen = [mo.sees(sc, faces.point(np.array([f]), np.array([best["offset_m"]])), faces.normal[[f]], [best["wall"]])[:, 0].sum()
            for f in np.flatnonzero(faces.wall == best["wall"])]
    assert 32 in seen


def test_cli_curve_solves_or_reads_a_curve_file(sc, tmp_path, capsys):
    base = tmp_path / "fig8"
    assert main(["-q", "figure", "curve", str(sc.source), "--M", "1:3", "--method", "greedy", "-o", str(base), "--json", "-"]) == 0
    solved = json.loads(capsys.readouterr().out)["results"]
    _check_png_svg(base)
    curve = tmp_path / "curve.json"
    assert main(["-q", "curve", str(sc.source), "--M", "1:3", "--method", "greedy", "--json", str(curve)]) == 0
    capsys.readouterr()
    assert main(["-q", "figure", "fig8", str(sc.source), "--from", str(curve), "-o", str(tmp_path / "c.svg"), "--json", "-"]) == 0
    read = json.loads(capsys.readouterr().out)["results"]
    assert [r["coverage"] for r in read] == pytest.approx([r["coverage"] for r in solved])
    assert (tmp_path / "c.svg").exists() and not (tmp_path / "c.png").exists()


def test_cli_layout_figure_and_errors(sc, tmp_path, capsys):
    assert main(["-q", "figure", "layout", str(sc.source), "-M", "2", "--method", "greedy", "-o", str(tmp_path / "l.png"),
                 "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["coverage"] == pytest.approx(data["placement"]["coverage"])
    assert main(["figure", "layout", str(sc.source), "-o", str(tmp_path / "l.png")]) == 2
    assert "needs a layout file" in capsys.readouterr().err
    assert main(["figure", "fig6", str(sc.source), "-o", str(tmp_path / "l.jpg")]) == 2
    assert "unknown figure format '.jpg'" in capsys.readouterr().err


def test_flight_figures_10_to_13_from_a_study(tmp_path, capsys):
    """The trajectories (Figs. 10-11) and errors (Figs. 12-13) figures draw the study's own curves."""
    from markeropt.reports.figures_flight import figure_errors, figure_trajectories
    from markeropt.localization import run_study

    p = tmp_path / "fly.toml"
    p.write_text(SCENARIO + '\n[[trajectory]]\nname = "across"\nwaypoints = [[0.6, 0.6], [3.4, 0.6], [3.4, 1.4]]\n')
    sc = load_scenario(p)
    markers = solve_placement(sc, 2, method="greedy").markers
    study = run_study(sc, markers, runs=2, seed=3, layouts=("given", "random"))
    fig = figure_trajectories(sc, study)
    assert [ax.get_title() for ax in fig.axes[:2]] == ["optimised layout, M = 2", "random layout, M = 2"]
    fig = figure_errors(sc, study)
    pm = study.layouts["given"].mean_curves()[0]
    drawn = fig.axes[0].lines[0].get_ydata()
    assert np.allclose(drawn, np.maximum(pm, 1e-4))
    assert "position error [m]" in fig.axes[0].get_ylabel() and "[deg²]" in fig.axes[3].get_ylabel()
    lay = tmp_path / "lay.json"
    lay.write_text(json.dumps({"markers": [m.to_dict() for m in markers]}))
    assert main(["-q", "figure", "fig12", str(p), "--layout", str(lay), "--runs", "2", "-o", str(tmp_path / "f12"),
                 "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["study"]["layouts"]) == {"given", "random"}
    _check_png_svg(tmp_path / "f12")


def test_curve_gain_is_per_added_marker():
    rows = [{"M": 1, "coverage": 0.1, "bound": None, "status": "heuristic", "method": "greedy"},
            {"M": 5, "coverage": 0.3, "bound": None, "status": "heuristic", "method": "greedy"},
            {"M": 10, "coverage": 0.4, "bound": None, "status": "heuristic", "method": "greedy"}]
    fig = figure_curve("x", rows)
    heights = [p.get_height() for p in fig.axes[1].patches]
    assert heights == pytest.approx([10.0, 5.0, 2.0])  # 10 points for the first, then 20/4 and 10/5
    assert fig.axes[1].get_legend().get_texts()[0].get_text() == "gain per added marker since the previous M"


def test_plan_figures_grow_with_the_plan_and_number_the_walls():
    import markeropt as mo
    from markeropt.reports.plotting import figure_size, plot_plan
    from tests._factory import scenario

    room1 = mo.load_scenario(__import__("pathlib").Path(__file__).resolve().parent.parent / "models" / "room1.toml")
    floor = scenario(boundary=[{"points": [[0, 0], [100, 0], [100, 30], [0, 30]]}], poses={"grid_m": 2.0, "headings": 4})
    (w1, h1), (w2, h2) = figure_size(room1), figure_size(floor)
    assert w1 == 8.0 and 8.0 <= w2 <= 40.0 and w2 > 3 * w1  # a 100 m floor gets room to be read
    assert abs(h2 / w2 - 0.3) < 1e-9  # its own aspect, not a room's clipped one
    ax = plot_plan(room1, walls=True, poses=False, slots=False)
    numbers = sorted(int(t.get_text()) for t in ax.texts)
    assert numbers == list(range(len(mo.site_of(room1).walls)))  # every wall, by the number layouts use
