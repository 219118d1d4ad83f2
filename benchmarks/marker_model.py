"""The marker model measured: what a layout covers when a real marker hangs on the wall.

    python -m benchmarks.marker_model [--models models/room1.toml,models/room2.toml] [--M 2,5,8,10]
                                      [--time-limit 60] [--json benchmarks/marker_model.json]
    python -m benchmarks.marker_model --table benchmarks/marker_model.json   # the markdown table

For each model and M, two layouts from ``solve_placement`` (the default path: slot MILP, polish,
continuous bound), each with the same time limit:

* **point**: solved under the paper's point model (``mo.paper_model``: a point at the marker's
  centre, hung exactly) — what the library optimised before the marker model;
* **whole**: solved under the default model (the whole 0.15 m marker seen, hung within ±1 cm).

Each layout is judged, at the coordinates it writes out, by the evaluation written apart from the
kernel (``mo.evaluate_sampled``: 41 points along each marker, each by the literal point rules):

* ``claimed``: the coverage the solve printed (its own model);
* ``point_at_printed`` / ``whole_at_printed``: the sampled coverage under each model;
* ``installed_worst``: the least sampled coverage (whole marker, no tolerance) over installations
  that move every marker by the same δ ∈ {−1, −0.5, +0.5, +1} cm along its wall — a real wall.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import markeropt as mo
from markeropt.io.atomic import write_atomic


def _shifted(sc, markers, delta: float) -> list[dict]:
    """The layout with every marker moved ``delta`` m along its wall, kept on the face."""
    faces = mo.site_of(sc).faces
    out = []
    for m in markers:
        f = faces.index(m.wall, m.face)
        out.append({"wall": m.wall, "face": m.face, "offset_m": min(max(m.offset_m + delta, 0.0), float(faces.length[f]))})
    return out


def judge(sc_whole, sc_point, res) -> dict:
    """The layout of ``res`` evaluated apart from the kernel, at its printed coordinates (mm)."""
    printed = [{"wall": m.wall, "face": m.face, "offset_m": round(m.offset_m, 3)} for m in res.markers]
    tol = sc_whole.markers.install_tolerance_m
    bare = sc_whole.markers.size_m / 2.0  # the physical marker, hung where it is
    inst = [mo.evaluate_sampled(sc_whole, _shifted(sc_whole, res.markers, d), half_width=bare).coverage
            for d in (-tol, -tol / 2, tol / 2, tol)]
    return {"claimed": res.coverage, "bound": res.bound, "status": res.status, "bound_scope": res.bound_scope,
            "slot_coverage": res.info.get("slot_coverage"), "slot_status": res.info.get("slot_status"),
            "point_at_printed": mo.evaluate_sampled(sc_point, printed).coverage,
            "whole_at_printed": mo.evaluate_sampled(sc_whole, printed).coverage,
            "installed_worst": min(inst), "runtime_s": round(res.runtime_s, 2)}


def run(models, Ms, time_limit) -> list[dict]:
    rows = []
    for path in models:
        whole = mo.load_scenario(path)
        point = mo.paper_model(whole)
        for M in Ms:
            for name, sc in (("point", point), ("whole", whole)):
                t0 = time.perf_counter()
                res = mo.solve_placement(sc, M, time_limit=time_limit)
                row = {"model": Path(path).stem, "M": M, "solved_under": name, **judge(whole, point, res),
                       "wall_s": round(time.perf_counter() - t0, 2)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    return rows


def table(rows) -> str:
    head = ("| model | M | solved under | claimed | status | bound | point model at printed | whole at printed "
            "| installed ±1 cm (worst) |\n|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(f"| {r['model']} | {r['M']} | {r['solved_under']} | {100 * r['claimed']:.3f} | {r['status']} "
                     f"| {100 * r['bound']:.3f} | {100 * r['point_at_printed']:.3f} | {100 * r['whole_at_printed']:.3f} "
                     f"| {100 * r['installed_worst']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="models/room1.toml,models/room2.toml")
    ap.add_argument("--M", default="2,5,8,10")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--json")
    ap.add_argument("--table")
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.loads(Path(a.table).read_text())["rows"]))
        return 0
    rows = run(a.models.split(","), [int(x) for x in a.M.split(",")], a.time_limit)
    if a.json:
        write_atomic(a.json, json.dumps({"command": "python -m benchmarks.marker_model " + " ".join(sys.argv[1:] if argv is None else argv),
                                         "time_limit": a.time_limit, "rows": rows}, indent=1))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
