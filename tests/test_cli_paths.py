"""Command-line paths no other test runs (issue 23, item 9): ``--time-limit`` reaching the solver and
the exit status of a time-limited solve, ``--M`` parse errors, importer errors through the CLI, and
a missing output folder.

Every bad input must be one line ``markeropt: error: [FILE: ]KEY: problem`` on stderr, exit status 2,
no traceback and nothing on stdout (docs/cli.md, "Exit status"). Each test names the mutation it catches.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import markeropt.cli.common as common
from markeropt.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
BOX = ROOT / "models" / "ci" / "box4x3.toml"
ROOM1 = ROOT / "models" / "room1.toml"


def _one_line(capsys) -> str:
    """The single stderr line of a refused command (and nothing on stdout)."""
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and out == "", (out, err)
    return lines[0]


# --- --time-limit and the exit status of a time-limited solve --------------------------------------------

def test_time_limit_reaches_the_solver_and_a_time_limited_solve_exits_0(tmp_path, capsys):
    """Room 1 with M = 8 has an 8.9 % gap at the root: no solver closes it in the 0.05 s the MILP
    keeps at least (``placement/milp.py``), so ``--time-limit 0.001`` must end with status
    ``time_limit``, the layout written with a proven bound above its slot coverage, and exit status 0
    (docs/cli.md: a time-limited solve is a result, not a failure).

    Catches: ``--time-limit`` parsed but not passed to ``solve_placement`` (the 300 s default runs:
    the run takes minutes and ends ``optimal``), the limit applied to the setup only, the status
    mapped to ``optimal`` at the limit (the bound would then be claimed met), the layout not written
    at a limit, and a time-limited solve returning a non-zero status such as the removed
    ``EXIT_NOT_OPTIMAL`` (3). (≈ 4 s: room 1's visibility.)"""
    out = tmp_path / "layout.json"
    assert main(["solve", str(ROOM1), "-M", "8", "--time-limit", "0.001", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "time limit 300 s" not in captured.err  # the given limit, not the default
    d = json.loads(out.read_text())
    assert d["status"] == "time_limit" and d["M"] == 8 and len(d["markers"]) == 8
    assert d["runtime_s"] < 60
    slot = d["info"]["slot_coverage"]
    assert d["bound"] > slot + 0.01 and d["gap"] > 0.01  # a real gap, honestly reported
    assert "note:" in captured.out  # the text result says why it is not optimal


def test_unused_exit_statuses_are_gone_and_the_used_ones_documented():
    """The decision of item 9: a time-limited solve exits 0, so ``EXIT_NOT_OPTIMAL`` (3, never
    returned) is removed, and so is ``EXIT_INTERRUPTED`` (signals return 128 + their number). Every
    exit status the code returns is in docs/cli.md's table. Catches an exit constant defined but never
    returned (the bug of the issue) and a status the code returns that the table does not list."""
    names = [n for n in common.__all__ if n.startswith("EXIT_")]
    assert names == ["EXIT_OK", "EXIT_ERROR", "EXIT_USAGE"]
    assert (common.EXIT_OK, common.EXIT_ERROR, common.EXIT_USAGE) == (0, 1, 2)
    assert not hasattr(common, "EXIT_NOT_OPTIMAL") and not hasattr(common, "EXIT_INTERRUPTED")
    cli = ROOT / "markeropt" / "cli"
    sources = "\n".join(p.read_text() for p in cli.glob("*.py") if p.name != "common.py")
    for n in names:
        assert re.search(rf"\b{n}\b", sources), f"{n} is never returned"
    doc = (ROOT / "docs" / "cli.md").read_text()
    table = doc[doc.index("## Exit status"):]
    for code in (0, 1, 2, 130, 141, 143):
        assert re.search(rf"^\| `{code}` \|", table, re.M), code


# --- --M of curve and front ---------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["curve", "front"])
@pytest.mark.parametrize("value,problem", [
    ("5:1", "the range '5:1' is empty: A:B needs A ≤ B"),  # an empty range
    ("a", "must be A:B or a comma list of whole numbers, not 'a'"),
    ("0", "must name numbers of markers ≥ 1, not '0'"),
    ("1:a", "must be A:B or a comma list of whole numbers, not '1:a'"),
    ("2,0", "must name numbers of markers ≥ 1, not '2,0'"),
])
def test_bad_M_is_one_line_naming_the_flag(command, value, problem, capsys):
    """Catches: ``parse_range`` letting an empty range through (``5:1`` would solve nothing and print
    an empty table, exit 0), M = 0 reaching the solver, a ``ValueError`` traceback for ``a``, and the
    message not naming ``--M``."""
    assert main([command, str(BOX), "--M", value, "--time-limit", "5"]) == 2
    assert _one_line(capsys) == f"markeropt: error: --M: {problem}"


def test_M_ranges_that_parse():
    """The accepted forms, both ends included. Catches an off-by-one in ``A:B`` (``range(a, b)``)."""
    assert common.parse_range("2:4") == [2, 3, 4]
    assert common.parse_range("3") == [3]
    assert common.parse_range("1,5,2") == [1, 5, 2]


# --- importer errors through the CLI --------------------------------------------------------------------

_MAP = "image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def _pgm(path: Path) -> None:
    path.write_bytes(b"P5\n4 4\n255\n" + bytes(16))


def _dxf(path: Path, insunits: int) -> None:
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = insunits
    doc.modelspace().add_lwpolyline([(0, 0), (4000, 0), (4000, 3000), (0, 3000)], close=True)
    doc.saveas(path)


def _import_error(tmp_path, capsys, plan: Path, *extra) -> str:
    out = tmp_path / "out.toml"
    assert main(["import", str(plan), "-o", str(out), *extra]) == 2
    assert not out.exists()  # nothing written
    return _one_line(capsys)


def test_unreadable_dxf(tmp_path, capsys):
    """Bytes that are no DXF. Catches ezdxf's ``DXFStructureError``/``IOError`` escaping as a traceback
    (or as exit 1) and a message without the file."""
    plan = tmp_path / "bad.dxf"
    plan.write_bytes(b"garbage\x00\x01 not a dxf\n")
    line = _import_error(tmp_path, capsys, plan)
    assert line.startswith(f"markeropt: error: {plan}: not a readable DXF file")


def test_missing_plan_file(tmp_path, capsys):
    """Catches a ``FileNotFoundError`` traceback for a plan that is not there."""
    plan = tmp_path / "none.dxf"
    line = _import_error(tmp_path, capsys, plan)
    assert line.startswith("markeropt: error: ") and str(plan) in line


@pytest.mark.parametrize("code,problem", [
    (99, "$INSUNITS: unsupported $INSUNITS code 99: pass --units"),
    (0, "$INSUNITS: the drawing is unitless ($INSUNITS = 0): say which unit it uses with --units mm|cm|m|in|ft"),
])
def test_unknown_or_missing_insunits(tmp_path, capsys, code, problem):
    """Catches an unknown ``$INSUNITS`` silently read as metres (a 4000 × 3000 mm room would become
    4 km wide, or fail later on the size guard with a misleading message), and a unitless drawing
    guessed instead of asked for."""
    plan = tmp_path / "plan.dxf"
    _dxf(plan, code)
    assert _import_error(tmp_path, capsys, plan) == f"markeropt: error: {plan}: {problem}"


def test_units_flag_overrides_an_unknown_insunits(tmp_path, capsys):
    """The way out the message names works: ``--units mm`` imports the drawing as 4 × 3 m. Catches
    ``--units`` not overriding ``$INSUNITS``."""
    plan = tmp_path / "plan.dxf"
    _dxf(plan, 99)
    out = tmp_path / "plan.toml"
    assert main(["-q", "import", str(plan), "-o", str(out), "--units", "mm", "--json", "-"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["walls"] == 4 and summary["boundary_edges"] == 4
    import markeropt as mo

    pts = mo.load_scenario(out).boundary.points
    assert {(round(x, 9), round(y, 9)) for x, y in pts} == {(0, 0), (4, 0), (4, 3), (0, 3)}


@pytest.mark.parametrize("value", ["-0.01", "abc", "nan", "inf"])
def test_gap_flag_refuses_a_bad_length(tmp_path, capsys, value):
    """``--gap-m`` takes metres ≥ 0; anything else is one error line, exit 2, nothing written. Catches a
    negative or NaN gap reaching the importer (or argparse's usage dump instead of one line)."""
    plan = tmp_path / "plan.dxf"
    _dxf(plan, 4)
    line = _import_error(tmp_path, capsys, plan, f"--gap-m={value}")
    assert line == f"markeropt: error: --gap-m: must be a number of metres ≥ 0, not {value!r}"


def test_gap_flag_joins_a_line_stopping_short(tmp_path, capsys):
    """A partition stopping 3 cm short of the wall: joined with ``--gap-m 0.05`` (a note says so), left
    loose with the default 1 cm and with ``--gap-m 0``. Catches the flag not reaching the importer."""
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 6
    doc.modelspace().add_lwpolyline([(0, 0), (4, 0), (4, 3), (0, 3)], close=True)
    doc.modelspace().add_line((2, 0), (2, 2.97))
    plan = tmp_path / "plan.dxf"
    doc.saveas(plan)
    notes = {}
    for gap in ("0.05", None, "0"):
        out = tmp_path / f"g{gap}.toml"
        assert main(["import", str(plan), "-o", str(out), "--json", "-", *(["--gap-m", gap] if gap else [])]) == 0
        notes[gap] = json.loads(capsys.readouterr().out)["notes"]
    assert any(n.startswith("1 line end(s) stopping less than 0.05 m short") for n in notes["0.05"])
    assert not any("stopping less than" in n for n in notes[None] + notes["0"])
    (tmp_path / "m.yaml").write_text(_MAP.format(image="m.pgm"))
    _pgm(tmp_path / "m.pgm")
    line = _import_error(tmp_path, capsys, tmp_path / "m.yaml", "--gap-m", "0.05")
    assert line == "markeropt: error: --gap-m: applies to DXF drawings only"


def test_bad_yaml_map_is_one_line(tmp_path, capsys):
    """Catches a YAML syntax error printed as a multi-line block or a traceback."""
    plan = tmp_path / "map.yaml"
    plan.write_text("image: [unclosed\n  - :\n")
    line = _import_error(tmp_path, capsys, plan)
    assert line.startswith(f"markeropt: error: {plan}: not valid YAML")


def test_yaml_map_that_is_not_a_mapping(tmp_path, capsys):
    """Catches a scalar YAML document reaching ``doc["image"]`` (a ``TypeError`` traceback)."""
    plan = tmp_path / "map.yaml"
    plan.write_text("just a string\n")
    assert _import_error(tmp_path, capsys, plan) == f"markeropt: error: {plan}: must be a YAML mapping with image, resolution, origin"


def test_map_with_an_unknown_mode(tmp_path, capsys):
    """map_server knows ``trinary``, ``scale`` and ``raw``. Catches an unknown ``mode`` silently read as
    trinary (another map than the one meant) and a message without the key."""
    _pgm(tmp_path / "m.pgm")
    plan = tmp_path / "map.yaml"
    plan.write_text(_MAP.format(image="m.pgm") + "mode: banana\n")
    assert _import_error(tmp_path, capsys, plan) == f"markeropt: error: {plan}: mode: must be trinary, scale or raw, not 'banana'"


def test_map_with_a_bad_resolution(tmp_path, capsys):
    """Catches a negative resolution mirroring the map instead of being refused."""
    _pgm(tmp_path / "m.pgm")
    plan = tmp_path / "map.yaml"
    plan.write_text(_MAP.format(image="m.pgm").replace("resolution: 0.05", "resolution: -1"))
    assert _import_error(tmp_path, capsys, plan) == f"markeropt: error: {plan}: resolution: must be a number > 0 (metres per cell), not -1"


def test_map_image_missing_or_unreadable(tmp_path, capsys):
    """Catches PIL's ``FileNotFoundError``/``UnidentifiedImageError`` escaping as a traceback."""
    plan = tmp_path / "map.yaml"
    plan.write_text(_MAP.format(image="missing.pgm"))
    assert _import_error(tmp_path, capsys, plan) == f"markeropt: error: {plan}: image: image '{tmp_path / 'missing.pgm'}' does not exist"
    (tmp_path / "notimg.pgm").write_text("hello\n")
    plan.write_text(_MAP.format(image="notimg.pgm"))
    line = _import_error(tmp_path, capsys, plan)
    assert line.startswith(f"markeropt: error: {tmp_path / 'notimg.pgm'}: cannot read the map image")


# --- a missing output folder ----------------------------------------------------------------------------

def test_missing_output_folder_is_refused_before_the_work(tmp_path, capsys):
    """Every output whose folder does not exist: one line naming the flag and the folder, exit 2,
    before anything is read or solved (the scenario given is not even there). Catches an output
    check skipped for one command (the work would run and fail at the end, or the folder be created
    silently), ``kit -o`` creating missing parents, and a message naming another flag."""
    nope = tmp_path / "nope"
    lay = tmp_path / "layout.json"  # never read: the outputs are checked first
    missing = str(tmp_path / "missing.toml")
    cases = [
        (["solve", missing, "-M", "2", "--json", str(nope / "l.json")], "--json"),
        (["solve", missing, "-M", "2", "--plot", str(nope / "l.png")], "--plot"),
        (["curve", missing, "--M", "1:2", "--json", str(nope / "c.json")], "--json"),
        (["front", missing, "--M", "1:2", "--plot", str(nope / "f.png")], "--plot"),
        (["evaluate", missing, str(lay), "--json", str(nope / "e.json")], "--json"),
        (["info", missing, "--plot", str(nope / "i.png")], "--plot"),
        (["import", str(tmp_path / "plan.dxf"), "-o", str(nope / "s.toml")], "-o"),
        (["kit", missing, str(lay), "-o", str(nope / "kit")], "-o"),
        (["figure", "fig6", missing, "-o", str(nope / "fig")], "-o"),
        (["simulate", missing, "--layout", str(lay), "--json", str(nope / "s.json")], "--json"),
    ]
    for argv, flag in cases:
        assert main(argv) == 2, argv
        assert _one_line(capsys) == f"markeropt: error: {flag}: folder {str(nope)!r} does not exist", argv
    assert not nope.exists()
