"""A whole floor, part by part (issue 29; docs/scaling.md, "A floor part by part").

    python -m benchmarks.floor [--rooms 1,2,4,8,16,32,46] [--doorways 4,16,46] [--views 2,4,8] [--M-per-room 3]
                               [--speedup-rooms 16] [--time-limit 60] [--real M,...] [--real-time-limit 300]
                               [--workers 1] [--json benchmarks/floor.json]
    python -m benchmarks.floor --table benchmarks/floor.json

Each sweep given an empty list ('' or 0) is skipped, and its rows in an existing --json are kept.

The measurements, each solve in this process, the default path (slots, polish, the continuous bound):

* **growth**: floors of n rooms of 6 × 5 m in a row with a pillar in each, each wall between two
  rooms closed (a shut door is a wall to a camera), M = ``--M-per-room`` × n, solved three ways
  side by side on the same instance — the default (``decompose=None``: the whole model first for
  a while, then part by part), part by part at once (``decompose=True``) and as one model
  (``decompose=False``): time to certify and status of each;
* **doorways**: the same floors with a 1 m doorway open in the middle of each wall between two rooms
  (M = ``--doorways-M-per-room`` × n), one part however many rooms: where the whole model does not
  certify, the part is split by the poses seen from both sides (the split-pose bound), the three
  modes side by side again;
* **views**: coverage by at least two markers (``min_views=2``) on closed floors of ``--views`` rooms,
  M = ``--views-M-per-room`` × n, the default, part by part and one model, side by side;
* **speed-up**: the closed floor of ``--speedup-rooms`` rooms solved part by part
  (``decompose=True``) serially and with its parts' solves on ``--workers`` local processes, back to
  back, each to its certificate: the ratio of the wall times and whether the two results are equal
  (layout, coverage, bound);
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
#: Width of the doorway in each dividing wall of the doorway sweep.
DOORWAY_M = 1.0


def row_of_rooms(n: int, w: float = 6.0, h: float = 5.0, doorway_m: float = 0.0):
    """n rooms of w × h m in a row, a 1 × 1 m pillar in each; the walls between them closed (a shut
    door is a wall to a camera), or, with ``doorway_m``, open in their middle that wide."""
    from tests._factory import scenario

    ends = [(0.0, h)] if doorway_m <= 0 else [(0.0, (h - doorway_m) / 2), ((h + doorway_m) / 2, h)]
    walls = [{"from": [w * i, a], "to": [w * i, b]} for i in range(1, n) for a, b in ends]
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
            "part_solves": dec.get("part_solves"), "double_counted": dec.get("double_counted"),
            "wall_s": round(time.perf_counter() - t, 2)}


def growth(rooms, per_room: int, time_limit: float, doorway_m: float = 0.0) -> list[dict]:
    out = []
    for n in rooms:
        sc = row_of_rooms(n, doorway_m=doorway_m)
        M = per_room * n
        auto, parts = _solve(sc, M, time_limit), _solve(sc, M, time_limit, decompose=True)
        whole = _solve(sc, M, time_limit, decompose=False)
        out.append({"rooms": n, "M": M, "poses": len(mo.site_of(sc).poses), "slots": len(mo.site_of(sc).slots),
                    "auto": auto, "parts": parts, "whole": whole,
                    "ratio": round(whole["wall_s"] / max(auto["wall_s"], 1e-9), 2)})
        print(f"{n:3d} rooms, M = {M:3d}: auto {auto['status']} {auto['wall_s']:7.1f} s, parts {parts['status']} "
              f"{parts['wall_s']:7.1f} s, whole {whole['status']} {whole['wall_s']:7.1f} s", flush=True)
    return out


def views(rooms, per_room: int, time_limit: float, q: int = 2) -> list[dict]:
    out = []
    for n in rooms:
        sc, M = row_of_rooms(n), per_room * n
        auto = _solve(sc, M, time_limit, min_views=q)
        parts = _solve(sc, M, time_limit, min_views=q, decompose=True)
        whole = _solve(sc, M, time_limit, min_views=q, decompose=False)
        out.append({"rooms": n, "M": M, "q": q, "auto": auto, "parts": parts, "whole": whole})
        print(f"{n:3d} rooms, M = {M:3d}, q = {q}: auto {auto['status']} {auto['wall_s']:7.1f} s, parts {parts['status']} "
              f"{parts['wall_s']:7.1f} s, whole {whole['status']} {whole['wall_s']:7.1f} s", flush=True)
    return out


def speedup(n: int, per_room: int, workers: int, time_limit: float) -> dict:
    """The closed floor of n rooms part by part, serially and on ``workers`` processes, back to back."""
    sc, M = row_of_rooms(n), per_room * n
    mo.site_of(sc).visibility  # noqa: B018 - the kernel once, outside both timings
    runs = {}
    for w in (1, workers):
        with process_executor(w) as executor:
            t = time.perf_counter()
            r = mo.solve_placement(sc, M, time_limit=time_limit, executor=executor, decompose=True)
            runs[w] = (r, time.perf_counter() - t)
    (a, ta), (b, tb) = runs[1], runs[workers]
    same = (a.status == b.status and a.coverage == b.coverage and a.bound == b.bound
            and [(m.wall, m.face, m.offset_m) for m in a.markers] == [(m.wall, m.face, m.offset_m) for m in b.markers])
    out = {"rooms": n, "M": M, "workers": workers, "status": [a.status, b.status], "serial_s": round(ta, 2),
           "workers_s": round(tb, 2), "speedup": round(ta / tb, 2), "same_result": same,
           "part_solves": (a.info.get("decomposition") or {}).get("part_solves")}
    print(f"{n} closed rooms, M = {M}, part by part: serial {ta:.1f} s, {workers} workers {tb:.1f} s "
          f"({out['speedup']:.2f}x), same result: {same}", flush=True)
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

    def parts(r):  # how the part split: groups, and the weight counted in two of them
        return (f"{r['parts']} groups, {100 * r['double_counted']:.1f} % counted twice" if r.get("double_counted")
                else f"{r['parts'] or 1} part{'s' if (r['parts'] or 1) > 1 else ''}")

    lines = []
    for key, head in (("growth", "rooms"), ("doorways", "rooms, doorways")):
        if not doc.get(key):
            continue
        lines += [""] if lines else []
        lines += [f"| {head} | M | poses | slots | default (auto) | parts at once | whole model |", "|---:|---:|---:|---:|---|---|---|"]
        for g in doc[key]:
            lines.append(f"| {g['rooms']} | {g['M']} | {g['poses']} | {g['slots']} | {cell(g['auto'])} | "
                         f"{cell(g['parts'])} ({parts(g['parts'])}) | {cell(g['whole'])} |")
    if doc.get("views"):
        def vcell(r):
            return f"{r['wall_s']:.1f} s" if r["status"] == "optimal" else f"{r['wall_s']:.1f} s, {100 * (r['gap'] or 0):.2f} % open"

        lines += ["", "| rooms, ≥ 2 views | M | default (auto) | part by part | one model |", "|---:|---:|---|---|---|"]
        lines += [f"| {v['rooms']} | {v['M']} | {vcell(v['auto'])} | {vcell(v['parts'])} | {vcell(v['whole'])} |"
                  for v in doc["views"]]
    if doc.get("speedup"):
        u = doc["speedup"]
        lines += ["", "| rooms | M | part solves | serial | workers | speed-up | same result |", "|---:|---:|---:|---:|---:|---:|---|",
                  f"| {u['rooms']} | {u['M']} | {u['part_solves']} | {u['serial_s']:.1f} s | {u['workers']}: {u['workers_s']:.1f} s | "
                  f"{u['speedup']:.2f}× | {'yes' if u['same_result'] else 'no'} |"]
    if doc.get("real"):
        lines += ["", "| floor M | status | coverage | bound | gap | slots: status | slot gap | parts | workers | wall s | limit s |",
                  "|---:|---|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
        for r in doc["real"]:
            sg = r["slot_bound"] / r["slot_coverage"] - 1.0
            lines.append(f"| {r['M']} | {r['status']} | {100 * r['coverage']:.3f} % | {100 * r['bound']:.3f} % | "
                         f"{100 * r['gap']:.3f} % | {r['slot_status']} | {100 * sg:.3f} % | {r['parts']} | {r.get('workers', 1)} | "
                         f"{r['wall_s']:.1f} | {r['time_limit_s']:g} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rooms", default="1,2,4,8,16,32,46", help="floor sizes of the growth sweep ('' for none)")
    ap.add_argument("--doorways", default="4,16,46", help="floor sizes of the doorway sweep ('' for none)")
    ap.add_argument("--M-per-room", type=int, default=3)
    ap.add_argument("--doorways-M-per-room", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--views", default="2,4,8", help="floor sizes of the min_views = 2 sweep ('' for none)")
    ap.add_argument("--views-M-per-room", type=int, default=3)
    ap.add_argument("--speedup-rooms", type=int, default=16, help="closed floor of the speed-up measurement (0 for none)")
    ap.add_argument("--real", default="50,100", help="M values on the real floor ('' for none)")
    ap.add_argument("--real-time-limit", type=float, default=300.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--table", type=Path, default=None, help="print the tables of a JSON written before")
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.loads(a.table.read_text())))
        return
    def sizes(arg):
        return [int(v) for v in arg.split(",") if v]

    # the sweeps asked for replace theirs in an existing JSON; the others stay as measured before
    doc = json.loads(a.json.read_text()) if a.json and a.json.exists() else {}
    if sizes(a.rooms):
        doc["growth"] = growth(sizes(a.rooms), a.M_per_room, a.time_limit)
    if sizes(a.doorways):
        doc["doorways"] = growth(sizes(a.doorways), a.doorways_M_per_room, a.time_limit, doorway_m=DOORWAY_M)
    if sizes(a.views):
        doc["views"] = views(sizes(a.views), a.views_M_per_room, a.time_limit)
    if a.speedup_rooms:
        doc["speedup"] = speedup(a.speedup_rooms, a.M_per_room, max(a.workers, 2), 600.0)
    if sizes(a.real):  # rows of another M, limit or worker count measured before are kept
        new = real_floor(sizes(a.real), a.real_time_limit, a.workers)
        key = lambda r: (r["M"], r["time_limit_s"], r.get("workers", 1))  # noqa: E731
        fresh = {key(r) for r in new}
        doc["real"] = sorted([r for r in doc.get("real", []) if key(r) not in fresh] + new, key=key)
    if a.json:
        write_atomic(a.json, json.dumps(doc, indent=1))
    print(table(doc))


if __name__ == "__main__":
    main()
