"""The flight study where the layout matters (docs/localization.md): which layout, by which objective,
keeps the drone tracked — on both rooms, with and without the IMU, every layout flying the same noise.

Layouts (M = 10 in room 1, 20 in room 2, as the published study):

* ``solve`` — the committed MILP layout of the paper study (docs/img/layout_ROOM.json), with the
  ``random`` and ``even`` layouts flown beside it;
* ``greedy`` — greedy + swap on grid coverage;
* ``two-view`` — the MILP for poses seeing ≥ 2 markers (``min_views=2``);
* ``path`` — the MILP on the scenario with ``[poses] path_weight = 10``: the poses a flight takes
  (near a ``[[trajectory]]`` leg, looking as the drone looks there) count ten times.

Every flight is ``markeropt simulate`` with its defaults (corners, χ² gate, PnP recovery)::

    python -m benchmarks.flight_study --runs 100 --json benchmarks/flight_study.json

prints the table of docs/localization.md (``--rooms room1`` and ``--rooms room2`` may run apart, in
two processes: each replaces its own room's rows in the JSON). The MILP layouts get ``--time-limit``
each (status and gap are printed); a time-limited layout may differ on another machine, so the
layouts used and every flight's result are written to ``benchmarks/flight_study_layouts/``, and
``--layouts DIR`` flies saved ones again.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
M_OF = {"room1": 10, "room2": 20}


def _arg(a) -> str:
    """Paths inside the repository are passed relative to it (the command runs there), so the JSON the
    flights write names no folder of this machine."""
    if isinstance(a, Path) and a.is_absolute() and a.is_relative_to(ROOT):
        return str(a.relative_to(ROOT))
    return str(a)


def _run(*args) -> None:
    subprocess.run([sys.executable, "-m", "markeropt", "-q", *map(_arg, args)], check=True, cwd=ROOT)


def _layouts(room: str, folder: Path, time_limit: float, reuse: Path | None) -> dict[str, Path]:
    """The greedy, two-view and path-weighted layouts of ``room`` (solved, or read from ``reuse``)."""
    M, scen = M_OF[room], ROOT / "models" / f"{room}.toml"
    out = {k: folder / f"{room}_{k}.json" for k in ("greedy", "two-view", "path")}
    if reuse is not None:
        return {k: reuse / p.name for k, p in out.items()}
    _run("solve", scen, "-M", M, "--method", "greedy", "--json", out["greedy"])
    _run("solve", scen, "-M", M, "--min-views", 2, "--time-limit", time_limit, "--threads", 1, "--json", out["two-view"])
    text = scen.read_text(encoding="utf-8")
    assert "\n[poses]\n" in text, "the room's file has a [poses] table"
    with tempfile.TemporaryDirectory() as tmp:
        weighted = Path(tmp) / f"{room}.toml"  # same name: the layout is for this room
        weighted.write_text(text.replace("\n[poses]\n", "\n[poses]\npath_weight = 10.0\n", 1), encoding="utf-8")
        _run("solve", weighted, "-M", M, "--time-limit", time_limit, "--threads", 1, "--json", out["path"])
    return out


def _fly(room: str, layout: Path, runs: int, imu: bool, only_given: bool, folder: Path) -> dict:
    res = folder / f"fly_{room}_{layout.stem}_{'imu' if imu else 'cv'}.json"
    _run("simulate", ROOT / "models" / f"{room}.toml", "--layout", layout, "--runs", runs, "--seed", 0,
         *(["--imu"] if imu else []), *(["--layouts", "given"] if only_given else []), "--json", res)
    return json.loads(res.read_text())["layouts"]


KEYS = ("blind_fraction", "time_lost_fraction", "time_lost_fraction_ci95", "lost_fraction", "lost_fraction_ci95",
        "ever_lost_fraction", "recoveries_per_flight", "median_position_error_in_view_m", "mean_position_error_m",
        "nees_in_band_fraction", "runs")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--rooms", default="room1,room2")
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds for each MILP layout")
    ap.add_argument("--layouts", type=Path, default=None, help="fly the layouts saved in this folder instead of solving")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "flight_study.json")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "flight_study_layouts",
                    help="folder of the layouts solved and of every flight's JSON")
    a = ap.parse_args(argv)
    folder = a.out.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    rooms = a.rooms.split(",")
    old = json.loads(a.json.read_text())["rows"] if a.json.is_file() else []
    rows = [r for r in old if r["room"] not in rooms]  # the other rooms' rows, from an earlier run
    for room in rooms:
        lay = _layouts(room, folder, a.time_limit, a.layouts)
        for imu in (False, True):
            flights = dict(_fly(room, ROOT / "docs" / "img" / f"layout_{room}.json", a.runs, imu, False, folder))
            flights["solve"] = flights.pop("given")
            for name, path in lay.items():
                flights[name] = _fly(room, path, a.runs, imu, True, folder)["given"]
            for name in ("solve", "random", "even", "greedy", "two-view", "path"):
                r = {k: flights[name].get(k) for k in KEYS}
                rows.append({"room": room, "predict": "IMU" if imu else "CV", "layout": name, **r})
                print(_row(rows[-1]), flush=True)
    a.json.write_text(json.dumps({"runs": a.runs, "time_limit_s": a.time_limit, "rows": rows}, indent=1))
    return 0


def _row(r: dict) -> str:
    ci = lambda v: f"[{v[0]:.3f}, {v[1]:.3f}]"  # noqa: E731
    nees = "—" if r["nees_in_band_fraction"] is None else f"{r['nees_in_band_fraction']:.2f}"
    return (f"| {r['room']} | {r['predict']} | {r['layout']} | {r['runs']} | {r['blind_fraction']:.3f} | "
            f"{r['time_lost_fraction']:.3f} {ci(r['time_lost_fraction_ci95'])} | {r['lost_fraction']:.3f} "
            f"{ci(r['lost_fraction_ci95'])} | {r['ever_lost_fraction']:.3f} | {r['recoveries_per_flight']:.2f} | "
            f"{r['median_position_error_in_view_m']:.3f} m | {r['mean_position_error_m']:.3f} m | {nees} |")


if __name__ == "__main__":
    raise SystemExit(main())
