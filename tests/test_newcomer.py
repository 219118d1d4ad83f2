"""What a newcomer tripped on (issue 30): each item checked on the real command line (a real
``python -m markeropt`` process where a signal or a file is involved)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from markeropt.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
BOX = ROOT / "models" / "ci" / "box4x3.toml"
ROOM1 = ROOT / "models" / "room1.toml"


def _popen(*argv, cwd, env=None):
    return subprocess.Popen([sys.executable, "-m", "markeropt", *map(str, argv)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
                            # a background test run ignores SIGINT, and so would the child: restore the default
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


# 2. the docs and --help name the engine that runs ---------------------------------------------------

def test_solve_help_names_the_default_engine(capsys):
    try:
        main(["solve", "--help"])
    except SystemExit:
        pass
    text = " ".join(capsys.readouterr().out.split())
    assert "HiGHS's proven bound" not in text and "(HiGHS MIP)" not in text
    assert "SCIP's tree" in text
    cli = (ROOT / "docs" / "cli.md").read_text()
    assert "[--solver scip|branch-and-cut|highs]" in cli
    assert "HiGHS's incumbent/bound/gap" not in (ROOT / "docs" / "user_guide.md").read_text()


# 3. simulate like its siblings -----------------------------------------------------------------------

def test_simulate_warns_about_a_layout_of_another_scenario(tmp_path, capsys):
    lay = tmp_path / "box.json"
    assert main(["-q", "solve", str(BOX), "-M", "2", "--method", "greedy", "--json", str(lay)]) == 0
    capsys.readouterr()
    assert main(["-q", "simulate", str(ROOM1), "--layout", str(lay), "--runs", "1", "--layouts", "given"]) == 0
    err = capsys.readouterr().err
    assert f"markeropt: warning: {lay}: the layout was saved for scenario 'box4x3', not 'room1'" in err


@pytest.mark.slow
def test_ctrl_c_during_simulate_keeps_the_runs_done(tmp_path):
    lay, out = tmp_path / "box.json", tmp_path / "out.json"
    assert main(["-q", "solve", str(BOX), "-M", "2", "--method", "greedy", "--json", str(lay)]) == 0
    proc = _popen("simulate", ROOM1, "--layout", lay, "--runs", "200", "--json", out, cwd=tmp_path,
                  env={"MARKEROPT_PROGRESS_S": "0.2"})
    seen, t0 = "", time.time()
    while time.time() - t0 < 120:  # wait until every layout has flown a span of runs
        line = proc.stderr.readline()
        seen += line
        if "runs of each layout done" in line and " 0 of" not in line or not line:
            break
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, seen + stderr
    assert out.exists(), seen + stderr
    doc = json.loads(out.read_text())
    assert doc["status"] == "interrupted" and 0 < doc["runs"] < 200, seen + stderr
    assert {s["runs"] for s in doc["layouts"].values()} == {doc["runs"]}  # the layouts compare run for run
    assert f"after {doc['runs']} of 200 runs of each layout; the runs done are in {out}" in stderr, stderr
    assert f"{doc['runs']} runs" in stdout, stdout


# 4. intervals within the quantity's support --------------------------------------------------------

def test_mean_intervals_stay_within_what_runs_can_take():
    from markeropt.localization.study import _mean_interval

    skewed = np.array([0.01] * 9 + [10.0])  # one runaway flight: the t-interval goes below zero
    t_half = stats.t.ppf(0.975, 9) * skewed.std(ddof=1) / np.sqrt(10)
    assert skewed.mean() - t_half < 0
    lo, hi = _mean_interval(skewed)
    assert 0 < lo <= skewed.mean() <= hi <= 10.0
    assert _mean_interval(skewed) == [lo, hi]  # seeded: the same data, the same interval
    frac = np.array([0.0, 0.0, 0.0, 1.0])
    lo, hi = _mean_interval(frac)
    assert 0.0 <= lo <= 0.25 <= hi <= 1.0
    assert _mean_interval(np.array([0.3, 0.3])) == [0.3, 0.3]
    lo, hi = _mean_interval(np.array([0.2, np.inf]))
    assert lo == 0.2 and hi == np.inf


# 5. a runaway estimate is a lost filter: restarted and counted -------------------------------------

def test_runaway_estimates_restart_and_are_counted():
    import markeropt as mo
    from markeropt.localization import FilterSettings, fly, marker_set, sample_trajectory

    room1 = mo.load_scenario(ROOM1)
    ms = marker_set(room1, mo.solve_placement(room1, 8, method="greedy").markers)
    g = sample_trajectory(room1.trajectories[1])  # blind at its first step: the guard acts before any fix
    pts = np.asarray(room1.boundary.points, dtype=float)
    diag = float(np.hypot(*(pts.max(axis=0) - pts.min(axis=0))))
    for shift in ([1000.0, 0, 0, 0, 0, 0], [0, 0, 40.0, 0, 0, 0]):  # far outside the plan; faster than any flight
        x0 = g.s[0] + np.array(shift)
        f = fly(room1, ms, g, FilterSettings(), np.random.default_rng(0), x0=x0)
        assert f.runaway[0] and f.runaways >= 1
        assert f.position_error.max() < diag  # never again outside the room
        k = int(np.flatnonzero(f.n_seen > 0)[0])  # the first markers in view re-initialise it
        assert f.recovered[k] and f.position_error[k] < 0.1
        paper = fly(room1, ms, g, FilterSettings(measurement="pixel"), np.random.default_rng(0), x0=x0)
        assert paper.runaway is None and paper.runaways == 0  # the paper's filter has no guard
    calm = fly(room1, ms, sample_trajectory(room1.trajectories[0]), FilterSettings(), np.random.default_rng(0))
    assert calm.runaways == 0  # lost in blind stretches (CV) but inside the plan: never restarted


# 6. units: what looks wrong and what to try ------------------------------------------------------------

def test_a_plan_in_millimetres_is_told_about_units(tmp_path, capsys):
    mm = tmp_path / "mm.toml"
    mm.write_text('name = "mm"\n[[boundary]]\npoints = [[0, 0], [4000, 0], [4000, 3000], [0, 3000]]\n')
    assert main(["info", str(mm)]) == 2
    err = capsys.readouterr().err
    assert "poses.grid_m: asks for about" in err and "the outline spans 4000 × 3000 m" in err
    assert "in metres" in err and "millimetres" in err and "--units" in err and "Traceback" not in err


def test_an_angle_in_radians_is_warned_about(tmp_path, caplog):
    import logging

    import markeropt as mo

    sc = tmp_path / "fov.toml"
    sc.write_text('name = "fov"\n[camera]\nfov_deg = 1.64\nmax_incidence_deg = 1.2\n'
                  '[[boundary]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3]]\n')
    with caplog.at_level(logging.WARNING, logger="markeropt"):
        mo.load_scenario(sc)
    text = caplog.text
    assert "camera.fov_deg: 1.64° is very small" in text and "1.64 rad would be 94°" in text
    assert "camera.max_incidence_deg: 1.2° is very small" in text and "69°" in text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="markeropt"):
        mo.load_scenario(BOX)
    assert "very small" not in caplog.text


def test_import_units_are_the_documented_list_and_checked_early(tmp_path, capsys):
    dxf = ROOT / "tests" / "data" / "real" / "woodshed_frame_plan.dxf"
    out = tmp_path / "w.toml"
    proc = subprocess.run([sys.executable, "-m", "markeropt", "import", str(dxf), "--units", "furlong", "-o", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "argument --units: invalid choice: 'furlong'" in proc.stderr
    t0 = time.perf_counter()
    assert main(["-q", "import", str(dxf), "--units", "km", "-o", str(out)]) == 2
    assert time.perf_counter() - t0 < 30  # refused before the arrangement (it ran for minutes)
    err = capsys.readouterr().err
    assert f"{dxf}: --units: the drawing spans" in err and "more than any building floor" in err and not out.exists()
    for unit in ("mm", "cm", "dm", "m", "km", "in", "ft", "yd"):
        assert unit in (ROOT / "docs" / "cli.md").read_text().split("[--units ")[1].split("]")[0].split("|")


def test_an_imported_plan_that_fails_names_the_drawing_not_the_unwritten_file(tmp_path, capsys):
    import ezdxf

    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 6  # metres
    doc.modelspace().add_lwpolyline([(0, 0), (4, 0), (4, 3), (0, 3)], close=True, dxfattribs={"layer": "walls"})
    dxf, tpl, out = tmp_path / "box.dxf", tmp_path / "tpl.toml", tmp_path / "b.toml"
    doc.saveas(dxf)
    # a template whose pose grid is fine for its own 1 m room and far too fine for the 4 × 3 m plan
    tpl.write_text("[poses]\ngrid_m = 0.005\nheadings = 8\n[[boundary]]\npoints = [[0, 0], [1, 0], [1, 1], [0, 1]]\n")
    assert main(["-q", "import", str(dxf), "--template", str(tpl), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"markeropt: error: {dxf}: poses.grid_m: asks for about")
    assert f"the plan as imported, its outline 4 × 3 m; {out} was not written" in err and not out.exists()


# 7. the reference's keys ------------------------------------------------------------------------------

def test_a_trajectory_outside_the_room_names_its_waypoint(tmp_path, capsys):
    sc = tmp_path / "t.toml"
    sc.write_text('name = "t"\n[[boundary]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3]]\n'
                  '[[trajectory]]\nname = "out"\nwaypoints = [[1, 1], [2, 2], [6, 1]]\n')
    assert main(["info", str(sc)]) == 2
    assert f"{sc}: trajectory[0].waypoints[2]: trajectory is outside the boundary (point (6, 1))" in capsys.readouterr().err
    ref = (ROOT / "docs" / "reference" / "scenario_file.md").read_text()
    assert "| `waypoints` |" in ref and "| `size_m` |" in ref


# 8. the importer's own output loads without a warning ---------------------------------------------

def test_an_imported_map_loads_without_warnings(tmp_path):
    out = tmp_path / "depot.toml"
    proc = subprocess.run([sys.executable, "-m", "markeropt", "import", str(ROOT / "tests" / "data" / "real" / "depot.yaml"),
                           "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
    info = subprocess.run([sys.executable, "-m", "markeropt", "info", str(out)], capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "warning" not in info.stderr, info.stderr


def test_overlap_probes_lie_inside_non_convex_obstacles():
    from markeropt.io.scenario_checks import _inner_point
    from markeropt.model.geometry import points_in_polygon

    u = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], dtype=float)  # a U: its mean is outside
    assert not points_in_polygon(u.mean(axis=0)[None], u)[0]
    for poly in (u, u[::-1]):
        assert points_in_polygon(_inner_point(poly)[None], poly)[0]


# 9. progress into a log: one line an interval ------------------------------------------------------

@pytest.mark.slow
def test_solve_progress_into_a_file_is_one_line_an_interval(tmp_path):
    err = tmp_path / "err.txt"
    with open(err, "w") as f:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "markeropt", "solve", str(ROOM1), "-M", "10", "--time-limit", "8"],
                              stdout=subprocess.PIPE, stderr=f, text=True, cwd=tmp_path, timeout=120,
                              env={**os.environ, "MARKEROPT_PROGRESS_S": "3"})
        took = time.perf_counter() - t0
    assert proc.returncode == 0
    text = err.read_text().splitlines()
    beats = [ln for ln in text if ln.endswith("...")]  # the heartbeat's, when no report came for 3 s
    lines = [ln for ln in text if "incumbent" in ln and ln not in beats]  # the solver's reports
    phases = {ln.split()[2] for ln in lines}
    assert lines and phases <= {"slots", "continuous"}
    assert len(lines) + len(beats) <= len(phases) + took / 3 + 1, text  # each phase's first, then one every 3 s
    times = [float(ln.split()[0]) for ln in lines]
    same = [b - a for (a, pa), (b, pb) in zip(zip(times, lines), zip(times[1:], lines[1:])) if pa.split()[2] == pb.split()[2]]
    assert all(gap >= 3 - 0.2 for gap in same), text


# 12. the small ones ---------------------------------------------------------------------------------

def test_a_bad_method_is_refused_before_loading_naming_the_flag(tmp_path):
    missing = tmp_path / "nowhere.toml"  # never read: the flag is checked first
    for cmd in (["solve", missing, "-M", "2"], ["curve", missing, "-M", "1:2"]):
        proc = subprocess.run([sys.executable, "-m", "markeropt", *map(str, cmd), "--method", "milpp"],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and "argument --method: invalid choice: 'milpp'" in proc.stderr, proc.stderr
        assert "nowhere.toml" not in proc.stderr
    from markeropt.placement.options import METHOD_NAMES
    from markeropt.placement.solve import METHODS

    assert tuple(METHODS) == METHOD_NAMES


def test_a_placement_repr_is_one_short_line():
    import markeropt as mo

    res = mo.solve_placement(mo.load_scenario(BOX), 3, method="greedy")
    r = repr(res)
    assert "\n" not in r and len(r) < 220 and r.startswith("Placement(method='greedy', status='heuristic', M=3")
    assert "markers=<3 markers>" in r and str(res) != r  # str stays the full summary


def test_marker_labels_stay_in_the_room_and_apart():
    import markeropt as mo
    from markeropt.model.geometry import points_in_polygon
    from markeropt.reports.plotting import _arrow_length, label_positions, plot_layout

    room1 = mo.load_scenario(ROOM1)
    res = mo.solve_placement(room1, 20, method="greedy")
    ax = plot_layout(room1, res.markers)
    texts = [t for t in ax.texts if t.get_text().isdigit()]
    assert sorted(int(t.get_text()) for t in texts) == list(range(20))
    pos = np.array([t.get_position() for t in texts])
    arrow = _arrow_length(room1)
    assert points_in_polygon(pos, room1.boundary.array).all()  # none off the plan, into the title or ticks
    d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(pos), 1)].min() >= arrow - 1e-9
    # back to back on a partition: each label on its marker's own side
    p = label_positions(np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([[0.0, 1.0], [0.0, -1.0]]), 0.45)
    assert p[0, 1] > 1.0 > p[1, 1]
