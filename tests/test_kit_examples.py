"""The scripts in examples/ run and produce what they say (in-process, into a temporary folder)."""
from __future__ import annotations

import runpy
import sys
from pathlib import Path

import markeropt as mo
import pytest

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
    # the MILP proves the optimum (56.25 % = baseline.json's box4x3 M = 2) and greedy gives no bound
    "quickstart.py": [r"box4x3: 192 poses, 60 slots on 4 mountable faces", r"M = 2: optimal over the slots",
                      r"coverage 56\.250 %  bound 56\.250 %", r"greedy on room1, M = 10: heuristic \(no bound\)"],
    # the answer the example exists to give: the smallest M reaching the target
    "choosing_m.py": [r"smallest M reaching 50 %: 7\b"],
}


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(OUTPUTS)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_example_runs(name, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [name, str(tmp_path)])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    for rel in OUTPUTS[name]:
        assert (tmp_path / rel).is_file(), rel
    out = capsys.readouterr().out
    assert out.strip()
    # not only "it ran": the lines that say what the example shows. Catches, e.g., quickstart's
    # MILP losing its certificate (status time_limit), or choosing_m answering a different M.
    import re

    for pattern in PURPOSE.get(name, []):
        assert re.search(pattern, out), (pattern, out)


def test_imported_dxf_example_has_the_window_unmountable(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["import_dxf.py", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / "import_dxf.py"), run_name="__main__")
    from markeropt import load_scenario

    sc = load_scenario(tmp_path / "plan.toml")
    bad = [j for j in range(len(mo.site_of(sc).walls)) if not mo.site_of(sc).walls.mountable[j]]
    assert len(bad) == 1 and sorted(map(tuple, [mo.site_of(sc).walls.start[bad[0]], mo.site_of(sc).walls.end[bad[0]]])) == [(0.0, 1.5), (0.0, 4.5)]
