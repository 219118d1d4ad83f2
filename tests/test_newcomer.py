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
