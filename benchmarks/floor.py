"""A whole floor, part by part (issue 29; docs/scaling.md, "A floor part by part").

    python -m benchmarks.floor [--rooms 1,2,4,8,16,32,46] [--M-per-room 2] [--time-limit 60]
                               [--real M,...] [--real-time-limit 300] [--workers 1] [--json benchmarks/floor.json]
    python -m benchmarks.floor --table benchmarks/floor.json

Two measurements, each solve in this process, the default path (slots, polish, the continuous bound):

* **growth**: floors of n rooms of 6 × 5 m in a row with a pillar in each, each wall between two
  rooms closed (a shut door is a wall to a camera), M = ``--M-per-room`` × n, solved three ways
  side by side on the same instance — the default (``decompose=None``: the whole model first for
  a while, then part by part), part by part at once (``decompose=True``) and as one model
  (``decompose=False``): time to certify and status of each;
* **the real floor**: the Tübingen floor of tests/data/real (46 rooms, 1,057 m²), imported once, at
  each M of ``--real`` with ``--real-time-limit``: status, coverage, bound and gap over the slots and
  over continuous positions, the parts, and the wall time against the limit (the command's time
  limit bounds it). ``--workers N`` runs the parts on N local processes.

The machine is shared: times are noisy; the ratio of one instance's two solves, run back to back,
much less so.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import markeropt as mo
from markeropt.io.atomic import write_atomic
from markeropt.parallel import process_executor

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT / "tests" / "data" / "real" / "tuebingen_sand_floor.dxf"


def row_of_rooms(n: int, w: float = 6.0, h: float = 5.0):
    """n rooms of w × h m in a row, a 1 × 1 m pillar in each; the walls between them closed (a shut
    door is a wall to a camera)."""
    from tests._factory import scenario

    walls = [{"from": [w * i, 0.0], "to": [w * i, h]} for i in range(1, n)]
    pillars = [{"points": [[w * i + 2.0, 2.0], [w * i + 3.0, 2.0], [w * i + 3.0, 3.0], [w * i + 2.0, 3.0]]} for i in range(n)]
    return scenario(boundary=[{"points": [[0, 0], [w * n, 0], [w * n, h], [0, h]]}], wall=walls, obstacle=pillars,
                    poses={"grid_m": 0.4, "headings": 8, "clearance_m": 0.3})


def _solve(sc, M, time_limit, executor=None, **kw) -> dict:
    t = time.perf_counter()
    r = mo.solve_placement(sc, M, time_limit=time_limit, executor=executor, **kw)
    dec = r.info.get("decomposition") or {}
    return {"status": r.status, "coverage": r.coverage, "bound": r.bound, "gap": r.gap,
            "slot_status": r.info.get("slot_status"), "slot_coverage": r.info.get("slot_coverage"),
            "slot_bound": r.info.get("slot_bound"), "parts": len(dec.get("parts") or []) or None,
            "part_solves": dec.get("part_solves"), "wall_s": round(time.perf_counter() - t, 2)}


def growth(rooms, per_room: int, time_limit: float) -> list[dict]:
    out = []
    for n in rooms:
        sc = row_of_rooms(n)
        M = per_room * n
        auto, parts = _solve(sc, M, time_limit), _solve(sc, M, time_limit, decompose=True)
        whole = _solve(sc, M, time_limit, decompose=False)
        out.append({"rooms": n, "M": M, "poses": len(mo.site_of(sc).poses), "slots": len(mo.site_of(sc).slots),
                    "auto": auto, "parts": parts, "whole": whole,
                    "ratio": round(whole["wall_s"] / max(auto["wall_s"], 1e-9), 2)})
        print(f"{n:3d} rooms, M = {M:3d}: auto {auto['status']} {auto['wall_s']:7.1f} s, parts {parts['status']} "
              f"{parts['wall_s']:7.1f} s, whole {whole['status']} {whole['wall_s']:7.1f} s", flush=True)
    return out


def real_floor(Ms, time_limit: float, workers: int) -> list[dict]:
    from markeropt.io.importers import import_plan

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        sc = import_plan(REAL, Path(tmp) / "floor.toml", units="m")
        mo.site_of(sc).visibility  # noqa: B018 - the kernel, timed apart from the solves
        load_s = time.perf_counter() - t
    out = []
    with process_executor(workers) as executor:
        for M in Ms:
            r = _solve(sc, M, time_limit, executor=executor)
            r.update(M=M, time_limit_s=time_limit, workers=workers, import_and_kernel_s=round(load_s, 1),
                     over_limit=round(r["wall_s"] / time_limit - 1.0, 4))
            out.append(r)
            print(f"floor M = {M}: {r['status']} coverage {100 * r['coverage']:.3f} % bound {100 * r['bound']:.3f} % "
                  f"gap {100 * r['gap']:.3f} %; slots {r['slot_status']} {100 * (r['slot_bound'] / r['slot_coverage'] - 1):.3f} %; "
                  f"{r['parts']} parts; {r['wall_s']:.1f} s for {time_limit:g} s", flush=True)
    return out


def table(doc: dict) -> str:
    def cell(r):  # wall time, and the gaps where not certified: over the slots / over continuous positions
        slot = r["slot_bound"] / r["slot_coverage"] - 1.0 if r["slot_coverage"] else 0.0
        return (f"{r['wall_s']:.1f} s" if r["status"] == "optimal" else
                f"{r['wall_s']:.1f} s, slots {100 * slot:.2f} %, continuous {100 * (r['gap'] or 0):.2f} %")

    lines = ["| rooms | M | poses | slots | default (auto) | parts at once | whole model |", "|---:|---:|---:|---:|---|---|---|"]
    for g in doc.get("growth", []):
        lines.append(f"| {g['rooms']} | {g['M']} | {g['poses']} | {g['slots']} | {cell(g['auto'])} | {cell(g['parts'])} | "
                     f"{cell(g['whole'])} |")
    if doc.get("real"):
        lines += ["", "| floor M | status | coverage | bound | gap | slots: status | slot gap | parts | wall s | limit s |",
                  "|---:|---|---:|---:|---:|---|---:|---:|---:|---:|"]
        for r in doc["real"]:
            sg = r["slot_bound"] / r["slot_coverage"] - 1.0
            lines.append(f"| {r['M']} | {r['status']} | {100 * r['coverage']:.3f} % | {100 * r['bound']:.3f} % | "
                         f"{100 * r['gap']:.3f} % | {r['slot_status']} | {100 * sg:.3f} % | {r['parts']} | "
                         f"{r['wall_s']:.1f} | {r['time_limit_s']:g} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rooms", default="1,2,4,8,16,32,46", help="floor sizes of the growth sweep ('' for none)")
    ap.add_argument("--M-per-room", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--real", default="50,100", help="M values on the real floor ('' for none)")
    ap.add_argument("--real-time-limit", type=float, default=300.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--table", type=Path, default=None, help="print the tables of a JSON written before")
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.loads(a.table.read_text())))
        return
    doc = {"growth": growth([int(v) for v in a.rooms.split(",") if v], a.M_per_room, a.time_limit),
           "real": real_floor([int(v) for v in a.real.split(",") if v], a.real_time_limit, a.workers)}
    if a.json:
        write_atomic(a.json, json.dumps(doc, indent=1))
    print(table(doc))


if __name__ == "__main__":
    main()
