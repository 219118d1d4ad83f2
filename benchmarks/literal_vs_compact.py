"""Literal vs compact: size and solve time of the paper's eqs. 2–13 (slot-linearised, big-M) against
the compact covering model, as the poses K, the walls L and the markers M grow — in one run.

    python -m benchmarks.literal_vs_compact [--time-limit 60] [--strengths flags,cover] [--json out.json]

Three sweeps from a base instance (a 5 × 3.5 m room, K random poses, slot spacing 0.5 m):
K = 20, 40, 80, 160, 320 (L = 9, M = 1); L = 4, 8, 9, 13 (K = 40, M = 1); M = 1, 2, 3, 4 (K = 40,
L = 9). Each literal solve gets ``--time-limit`` seconds and one thread; a sweep stops growing
once every literal strength has hit the limit (the model "stops being solvable in 60 s" there).
Compact: the covering model of cover.py with no reductions (one row per pose) solved by HiGHS, and
``solve_placement`` (reductions + start), same thread count. Printed: variables, constraints,
non-zeros, seconds, status and coverage of each.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import markeropt as mo
from markeropt.io.atomic import write_atomic
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.highs_model import build_highs
from markeropt.io.scenario_file import scenario_from_dict
from markeropt.solvers.highs import solve_cover_highs
from markeropt.placement.literal import solve_literal

OBSTACLES = [
    {"points": [[2, 1.2], [2.6, 1.2], [2.6, 1.8], [2, 1.8]]},
    {"points": [[0.8, 2.4], [1.3, 2.4], [1.3, 2.9], [0.8, 2.9]]},
]
PARTITION = {"from": [3.6, 0.0], "to": [3.6, 1.6]}


def instance(K: int, L: int):
    """The base room with L walls: 4 (empty), 8 (+ pillar), 9 (+ partition), 13 (+ second pillar)."""
    obstacles = [] if L < 8 else OBSTACLES[: 1 if L < 13 else 2]
    # the paper's point model: the literal formulation models a marker as a point (docs/marker_model.md)
    return mo.paper_model(scenario_from_dict({
        "name": f"K{K}-L{L}",
        "camera": {"fov_deg": 94.0, "range_m": 4.0},
        "markers": {"slot_spacing_m": 0.5},
        "poses": {"random": K, "seed": 1, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [5, 0], [5, 3.5], [0, 3.5]]}],
        "obstacle": obstacles,
        "wall": [PARTITION] if L >= 9 else [],
    }))


def compact(sc, M, time_limit):
    model = reduce_cover(slot_candidates(sc), aggregate=False, dominance=False)
    h, layout = build_highs(model, M)
    size = {"variables": layout["n_cols"], "constraints": layout["n_rows"], "nonzeros": int(h.getNumNz())}
    out = solve_cover_highs(model, M, time_limit=time_limit, threads=1)
    t = time.perf_counter()
    ours = mo.solve_placement(sc, M, time_limit=time_limit, threads=1, polish=False)  # the slot MILP, as the literal
    return {**size, "status": out.status, "coverage": out.objective / model.total_weight, "time_s": out.runtime_s,
            "solve_placement_s": time.perf_counter() - t, "solve_placement_coverage": ours.coverage}


def literal(sc, M, time_limit, strength):
    t = time.perf_counter()
    r = solve_literal(sc, M, time_limit=time_limit, threads=1, strength=strength)
    return {**r.info["model"], "status": r.status, "coverage": r.coverage, "bound": r.bound,
            "time_s": time.perf_counter() - t, "build_s": r.info.get("build_s")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--strengths", default="flags,cover")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    strengths = args.strengths.split(",")
    sweeps = {
        "K": [(K, 9, 1) for K in (20, 40, 80, 160, 320)],
        "L": [(40, L, 1) for L in (4, 8, 9, 13)],
        "M": [(40, 9, M) for M in (1, 2, 3, 4)],
    }
    rows = []
    print(f"{'sweep':5} {'K':>4} {'L':>3} {'M':>2} {'S':>4} | {'model':14} {'vars':>7} {'cons':>7} {'nnz':>8} "
          f"{'time s':>7} {'status':10} {'coverage':>8}")
    for name, points in sweeps.items():
        alive = set(strengths)
        for K, L, M in points:
            if not alive:
                break
            sc = instance(K, L)
            c = compact(sc, M, args.time_limit)
            row = {"sweep": name, "K": len(mo.site_of(sc).poses), "L": len(mo.site_of(sc).walls), "M": M, "S": len(mo.site_of(sc).slots), "compact": c}
            head = f"{name:5} {row['K']:4d} {row['L']:3d} {M:2d} {row['S']:4d} |"
            print(f"{head} {'compact':14} {c['variables']:7d} {c['constraints']:7d} {c['nonzeros']:8d} "
                  f"{c['time_s']:7.2f} {c['status']:10} {c['coverage']:8.4f}   (solve_placement {c['solve_placement_s']:.2f} s)",
                  flush=True)
            for st in strengths:
                if st not in alive:
                    continue
                lit = literal(sc, M, args.time_limit, st)
                row[f"literal_{st}"] = lit
                print(f"{head} {'literal/' + st:14} {lit['variables']:7d} {lit['constraints']:7d} {lit['nonzeros']:8d} "
                      f"{lit['time_s']:7.2f} {lit['status']:10} {lit['coverage']:8.4f}   (bound {lit['bound'] if lit['bound'] is None else round(lit['bound'], 4)})",
                      flush=True)
                if lit["status"] != "optimal":
                    alive.discard(st)
            rows.append(row)
    if args.json is not None:
        write_atomic(args.json, json.dumps({"time_limit_s": args.time_limit, "threads": 1, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
