"""The command line at its edges (issue 21): outputs checked before the work, the default time limit,
signals, size guards, geometry and layout sanity, the small ones, file modes, progress.

Each test runs the real CLI (``main([...])`` or a real ``python -m markeropt`` process for signals,
pipes and umasks) on small scenarios and checks the exit status, the one-line message and the files.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from markeropt.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
BOX = ROOT / "models" / "ci" / "box4x3.toml"
ROOM1 = ROOT / "models" / "room1.toml"
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}

BOX_TOML = """name = "box"
[poses]
grid_m = 0.5
headings = 8
clearance_m = 0.3
[[boundary]]
points = [[0, 0], [4, 0], [4, 3], [0, 3]]
"""


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _run(*argv, env=None, cwd=None, umask=None, timeout=120):
    pre = None if umask is None else (lambda: os.umask(umask))
    return subprocess.run([sys.executable, "-m", "markeropt", *map(str, argv)], capture_output=True, text=True,
                          env={**ENV, **(env or {})}, cwd=cwd, preexec_fn=pre, timeout=timeout)


@pytest.fixture
def layout(tmp_path):
    """A solved layout of the box (3 markers)."""
    out = tmp_path / "layout.json"
    assert main(["-q", "solve", str(BOX), "-M", "3", "--json", str(out)]) == 0
    return out


# 1. every output checked before the work -------------------------------------------------------------

def _bad_outputs(tmp_path, layout_file):
    afile = tmp_path / "afile"
    afile.write_text("x")
    d = tmp_path / "adir"
    d.mkdir()
    box, lay = str(BOX), str(layout_file)
    return [
        (["solve", box, "-M", "2", "--json", str(d)], "--json", "is a folder"),
        (["solve", box, "-M", "2", "--json", str(afile / "x.json")], "--json", "is not a folder"),
        (["solve", box, "-M", "2", "--json", "/proc/x.json"], "--json", "cannot write"),
        (["solve", box, "-M", "2", "--plot", str(tmp_path / "p.xyz")], "--plot", "unknown plot format"),
        (["solve", box, "-M", "2", "--plot-value", str(tmp_path / "v")], "--plot-value", "no format suffix"),
        (["curve", box, "--M", "1:2", "--json", str(afile / "c.json")], "--json", "is not a folder"),
        (["curve", box, "--M", "1:2", "--plot", str(tmp_path / "c.bad")], "--plot", "unknown plot format"),
        (["front", box, "--M", "1:2", "--plot", "/proc/f.png"], "--plot", "cannot write"),
        (["evaluate", box, lay, "--json", str(d)], "--json", "is a folder"),
        (["import", str(tmp_path / "plan.dxf"), "-o", "/proc/s.toml"], "-o", "cannot write"),
        (["import", str(tmp_path / "plan.dxf"), "-o", str(tmp_path / "s.toml"), "--json", str(afile / "j")], "--json", "not a folder"),
        (["kit", box, lay, "-o", str(afile)], "-o", "is not a folder"),
        (["kit", box, lay, "-o", str(tmp_path / "kit"), "--json", "/proc/k.json"], "--json", "cannot write"),
        (["figure", "fig6", box, "-o", "/proc/fig"], "-o", "cannot write"),
        (["simulate", box, "--layout", lay, "--plot", str(tmp_path / "s.nope")], "--plot", "unknown plot format"),
        (["info", box, "--plot", str(tmp_path / "i.txt")], "--plot", "unknown plot format"),
    ]


def test_outputs_checked_before_the_work(tmp_path, layout, capsys):
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for argv, flag, problem in _bad_outputs(tmp_path, layout):
        t0 = time.perf_counter()
        assert main(argv) == 2, argv
        out, err = capsys.readouterr()
        line = _one_line(err)
        assert line.startswith(f"markeropt: error: {flag}: ") and problem in line, (argv, line)
        assert out == "" and time.perf_counter() - t0 < 5, argv  # nothing solved
    assert sorted(p.name for p in tmp_path.rglob("*")) == before + ["afile", "adir"] or \
        not (set(p.name for p in tmp_path.rglob("*")) - set(before) - {"afile", "adir"})  # nothing written
    assert not (tmp_path / "kit").exists()


# 2. a default time limit ----------------------------------------------------------------------------

def test_default_time_limit_is_said_and_documented(capsys):
    assert main(["solve", str(BOX), "-M", "2"]) == 0
    assert "time limit 300 s" in capsys.readouterr().err
    assert main(["solve", str(BOX), "-M", "2", "--time-limit", "none"]) == 0
    assert "time limit" not in capsys.readouterr().err
    assert main(["solve", str(BOX), "-M", "2", "--time-limit", "-3"]) == 2
    assert "--time-limit" in _one_line(capsys.readouterr().err)
    for cmd in ("solve", "curve", "front"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "default 300" in capsys.readouterr().out, cmd


# 3. signals -----------------------------------------------------------------------------------------

def _start(argv, cwd):
    return subprocess.Popen([sys.executable, "-m", "markeropt", *map(str, argv)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=cwd, env=ENV, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(stream, text, timeout=90):
    seen, t0 = "", time.time()
    while time.time() - t0 < timeout:
        line = stream.readline()
        seen += line
        if text in line or not line:
            return seen
    return seen


def test_sigterm_during_solve_writes_the_layout_and_exits_143(tmp_path):
    out = tmp_path / "layout.json"
    proc = _start(["solve", ROOM1, "-M", "12", "--json", out], tmp_path)
    seen = _wait_for(proc.stderr, "incumbent")
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, seen + stderr
    assert "Traceback" not in stderr
    data = json.loads(out.read_text())
    assert data["status"] == "interrupted" and len(data["markers"]) == 12 and data["bound"] is not None


@pytest.mark.slow
def test_ctrl_c_stops_the_whole_curve_and_keeps_the_part_done(tmp_path):
    out = tmp_path / "curve.json"
    proc = _start(["curve", ROOM1, "--M", "3,12,13,14", "--json", out], tmp_path)
    _wait_for(proc.stdout, "continuous")  # M = 3's row (its bound's scope) is printed; M = 12 runs
    time.sleep(1.5)
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert time.time() - t0 < 30  # not M = 13 and 14 after it
    assert "Traceback" not in stderr
    data = json.loads(out.read_text())
    assert data["status"] == "interrupted"
    assert [r["M"] for r in data["results"]][:1] == [3] and len(data["results"]) <= 2


def test_ctrl_c_early_is_no_traceback(tmp_path):
    proc = _start(["solve", ROOT / "models" / "room2.toml", "-M", "20", "--json", tmp_path / "l.json"], tmp_path)
    time.sleep(1.5)  # start-up: imports, the scenario, the poses
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr


# 4. size guards -------------------------------------------------------------------------------------

@pytest.mark.parametrize("poses, key", [("headings = 1e20", "poses.headings"), ("random = 1e12", "poses.random"),
                                        ("grid_m = 1e-5", "poses.grid_m"), ("random = 5e7", "poses.random")])
def test_size_guards_refuse_before_allocating(tmp_path, capsys, poses, key):
    f = tmp_path / "big.toml"
    f.write_text(f"[poses]\n{poses}\n[[boundary]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3]]\n")
    t0 = time.perf_counter()
    assert main(["info", str(f)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{key}:" in line and "MARKEROPT_MAX_POSES" in line
    assert time.perf_counter() - t0 < 5


def test_size_guard_override_and_coordinates_and_nesting(tmp_path, capsys, monkeypatch):
    f = tmp_path / "r.toml"
    f.write_text("[poses]\nrandom = 2000\n[[boundary]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3]]\n")
    monkeypatch.setenv("MARKEROPT_MAX_POSES", "1000")
    assert main(["info", str(f)]) == 2
    assert "limit 1000" in _one_line(capsys.readouterr().err)
    monkeypatch.setenv("MARKEROPT_MAX_POSES", "3000")
    assert main(["info", str(f)]) == 0
    capsys.readouterr()
    far = tmp_path / "far.toml"
    far.write_text("[[boundary]]\npoints = [[0, 0], [1e12, 0], [1e12, 3e11], [0, 3e11]]\n")
    assert main(["info", str(far)]) == 2
    assert "MARKEROPT_MAX_COORDINATE_M" in _one_line(capsys.readouterr().err)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    assert main(["info", str(deep)]) == 2
    assert "nested too deeply" in _one_line(capsys.readouterr().err)
    lay = tmp_path / "deep_layout.json"
    lay.write_text('{"markers": ' + "[" * 100000 + "]" * 100000 + "}")
    assert main(["evaluate", str(BOX), str(lay)]) == 2
    assert "nested too deeply" in _one_line(capsys.readouterr().err)


# 5. geometry accepted silently ------------------------------------------------------------------------

@pytest.mark.parametrize("extra, key, problem", [
    ("[[wall]]\nfrom = [1, 1]\nto = [1, 2]\n[[wall]]\nfrom = [1, 2]\nto = [1, 1]\n", "wall[1]", "duplicates wall[0]"),
    ("[[wall]]\nfrom = [1, 0]\nto = [3, 0]\n", "wall[0]", "lies along edge 0 of the boundary"),
    ("[[interest]]\npoints = [[10, 10], [12, 10], [12, 12]]\n", "interest[0].points", "outside the boundary"),
    ("[markers]\nedge_margin_m = 2.5\n", "markers.edge_margin_m", "leaves no slot"),
])
def test_geometry_errors(tmp_path, capsys, extra, key, problem):
    f = tmp_path / "g.toml"
    f.write_text(BOX_TOML + extra)
    assert main(["info", str(f)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{key}: " in line and problem in line, line


@pytest.mark.parametrize("extra, key, problem", [
    ("[[obstacle]]\npoints = [[1, 1], [2, 1], [2, 2], [1, 2]]\n[[obstacle]]\npoints = [[1.5, 1.5], [2.5, 1.5], [2.5, 2.5], [1.5, 2.5]]\n",
     "obstacle[1]", "overlaps obstacle[0]"),
    ("[[obstacle]]\npoints = [[1, 1], [2, 1], [2, 2], [1, 2]]\n[[wall]]\nfrom = [0.5, 1.5]\nto = [3, 1.5]\n",
     "wall[0]", "runs through obstacle[0]"),
])
def test_geometry_warnings(tmp_path, caplog, extra, key, problem):
    f = tmp_path / "g.toml"
    f.write_text(BOX_TOML + extra)
    with caplog.at_level(logging.WARNING, logger="markeropt"):
        assert main(["info", str(f)]) == 0
    assert any(key in r.getMessage() and problem in r.getMessage() for r in caplog.records), caplog.text


# 6. layouts sanity-checked -----------------------------------------------------------------------------

def test_layout_sanity_evaluate_warns_kit_refuses(tmp_path, layout, capsys):
    doc = json.loads(layout.read_text())
    m = doc["markers"][0]
    near = {**m, "offset_m": m["offset_m"] + 0.03}
    for k in ("x", "y"):
        near.pop(k, None)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**doc, "scenario": "another", "markers": [m, dict(m), near]}))
    capsys.readouterr()
    assert main(["evaluate", str(BOX), str(bad)]) == 0
    err = capsys.readouterr().err
    assert "identical" in err and "closer than [markers] min_separation_m" in err and "'another'" in err
    kit = tmp_path / "kit"
    assert main(["kit", str(BOX), str(bad), "-o", str(kit)]) == 2
    assert "--force" in _one_line(capsys.readouterr().err)
    assert not kit.exists()


# 7. the small ones --------------------------------------------------------------------------------------

def test_small_ones(tmp_path, capsys):
    assert main(["solve", str(BOX), "-M", "2", "--seed", "-1"]) == 2
    assert "--seed" in _one_line(capsys.readouterr().err)
    assert main(["solve", str(BOX), "-M", "2", "--min-views", "5"]) == 2
    assert "--min-views" in _one_line(capsys.readouterr().err)
    assert main(["info", str(tmp_path)]) == 2
    assert "is a directory" in _one_line(capsys.readouterr().err)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + BOX_TOML.encode())
    assert main(["info", str(bom)]) == 0
    capsys.readouterr()
    out = tmp_path / "wall.toml"
    out.write_text(BOX_TOML + "[[wall]]\nfrom = [1, 1]\nto = [9, 1]\n")
    assert main(["info", str(out)]) == 2
    assert "np.float64" not in _one_line(capsys.readouterr().err)
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.startswith("markeropt ")
    for argv in (["--help"], ["simulate", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        assert "example" in capsys.readouterr().out


def test_json_dash_is_stdout(tmp_path):
    r = _run("solve", BOX, "-M", "2", "--json", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["M"] == 2
    assert not (tmp_path / "-").exists()


def test_broken_pipe_exits_quietly(tmp_path):
    r = subprocess.run(f"{sys.executable} -m markeropt solve {BOX} -M 6 | head -1", shell=True, capture_output=True, text=True,
                       env=ENV, cwd=tmp_path, timeout=120)
    assert len(r.stdout.splitlines()) == 1
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr


# 8. file modes --------------------------------------------------------------------------------------------

def test_files_honour_the_umask(tmp_path):
    r = _run("solve", BOX, "-M", "3", "--json", "l.json", "--plot", "l.png", cwd=tmp_path, umask=0o027)
    assert r.returncode == 0, r.stderr
    r = _run("kit", BOX, "l.json", "-o", "kit", cwd=tmp_path, umask=0o027)
    assert r.returncode == 0, r.stderr
    files = [tmp_path / "l.json", tmp_path / "l.png"] + [p for p in (tmp_path / "kit").rglob("*") if p.is_file()]
    assert any(p.name == "markers.pdf" for p in files) and any(p.suffix == ".png" and "marker_" in p.name for p in files)
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == 0o640, p


# 9. progress -----------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_progress_lines_on_stderr_and_quiet_silences(tmp_path):
    env = {"MARKEROPT_PROGRESS_S": "0.3"}
    r = _run("curve", ROOM1, "--M", "3,4", "--time-limit", "none", env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "solving M = " in r.stderr
    assert [ln.split()[0] for ln in r.stdout.splitlines()] == ["M", "3", "4"]  # results only
    r = _run("-q", "curve", ROOM1, "--M", "3,4", "--time-limit", "none", env=env, cwd=tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr


# 5. the curve on the cores it is given ------------------------------------------------------------------

def test_curve_on_workers_equals_the_serial_curve(tmp_path):
    serial, par = tmp_path / "serial.json", tmp_path / "workers.json"
    assert main(["curve", str(BOX), "--M", "1:4", "--time-limit", "none", "--json", str(serial)]) == 0
    assert main(["curve", str(BOX), "--M", "1:4", "--time-limit", "none", "--workers", "2", "--json", str(par)]) == 0
    a, b = (json.loads(p.read_text()) for p in (serial, par))
    assert a["status"] == b["status"] == "complete"
    key = ("M", "coverage", "bound", "status")
    assert [[r[k] for k in key] for r in a["results"]] == [[r[k] for k in key] for r in b["results"]]
    assert all(r["status"] == "optimal" for r in b["results"])


@pytest.mark.parametrize("extra, part", [(["--workers", "0"], "--workers: must be a whole number ≥ 1"),
                                         (["--workers", "2", "--dask", "tcp://127.0.0.1:1"], "--workers: runs the values")])
def test_curve_workers_bad_values(tmp_path, capsys, extra, part):
    assert main(["curve", str(BOX), "--M", "1:2", *extra]) == 2
    assert part in _one_line(capsys.readouterr().err)


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_and_keeps_the_part_done(tmp_path):
    out = tmp_path / "curve.json"
    proc = _start(["curve", ROOM1, "--M", "3,12,13,14", "--workers", "2", "--threads", "1", "--json", out], tmp_path)
    _wait_for(proc.stdout, "continuous")  # M = 3's row (its bound's scope) is printed; M = 12 and 13 run
    time.sleep(1.5)
    t0 = time.time()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert time.time() - t0 < 20  # the workers were stopped, not waited for
    assert "Traceback" not in stderr
    data = json.loads(out.read_text())
    assert data["status"] == "interrupted" and [r["M"] for r in data["results"]] == [3]


def test_every_marker_count_takes_both_spellings(tmp_path, capsys):
    # -M and --M alike on solve, curve and front (a newcomer's `curve -M 1:3` was refused)
    from markeropt.cli.main import main as cli

    box = str(ROOT / "models" / "ci" / "box4x3.toml")
    outs = []
    for args in (["solve", box, "-M", "2"], ["solve", box, "--M", "2"], ["curve", box, "-M", "1:2"],
                 ["curve", box, "--M", "1:2"], ["front", box, "-M", "1:2"], ["front", box, "--M", "1:2"]):
        assert cli(["-q", *args, "--json", str(tmp_path / "out.json")]) == 0, args
        outs.append(json.loads((tmp_path / "out.json").read_text()))
    assert outs[0]["coverage"] == outs[1]["coverage"] and outs[0]["M"] == outs[1]["M"] == 2
    assert [r["M"] for r in outs[2]["results"]] == [r["M"] for r in outs[3]["results"]] == [1, 2]
    assert outs[4]["points"] == outs[5]["points"]
