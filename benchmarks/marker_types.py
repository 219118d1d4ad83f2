"""Marker types under a budget on the paper's rooms: what the exact solve proves, and the mix it picks.

    python -m benchmarks.marker_types [--budgets 2,3,4,6] [--whycon-cost 1.5] [--time-limit 60]
                                      [--solver scip|branch-and-cut|highs] [--no-hull] [--json benchmarks/marker_types.json]

Types: ArUco (range 4.4 m, cost 1) and WhyCon (range 13.181 m, cost ``--whycon-cost``), both with the
rooms' triangle range model. For each room and budget: status, coverage, proven bound, seconds, the
markers of each type, and the model size after the reductions (docs/marker_types.md). ``--no-hull``
solves with the plain budget row only. Prints Markdown.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import markeropt as mo
from markeropt.io.atomic import write_atomic
from markeropt.model.scenario import MarkerType

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="room1,room2")
    ap.add_argument("--budgets", default="2,3,4,6")
    ap.add_argument("--whycon-cost", type=float, default=1.5)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--solver", default="scip", choices=("scip", "branch-and-cut", "highs"))
    ap.add_argument("--no-hull", action="store_true", help="only the plain budget row (no integer-hull facets)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    types = (MarkerType("aruco", 4.4, 1.0), MarkerType("whycon", 13.181, args.whycon_cost))
    rows = []
    for name in args.models.split(","):
        sc = replace(mo.load_scenario(ROOT / "models" / f"{name}.toml"), marker_types=types)
        for B in (float(b) for b in args.budgets.split(",")):
            r = mo.solve_placement(sc, budget=B, time_limit=args.time_limit, solver=args.solver, hull=not args.no_hull)
            rows.append({"scenario": name, "budget": B, "status": r.status, "coverage": r.coverage, "bound": r.bound,
                         "gap": r.gap, "seconds": r.runtime_s, "cost": r.info["cost"], "types": r.info["types"],
                         "columns": r.info["model"]["columns_after_dominance"], "candidates": r.info["candidates"]["count"],
                         "nodes": r.nodes})
            print(f"# {name} budget {B:g}: {r.status} {100 * r.coverage:.3f} % bound {100 * r.bound:.3f} % "
                  f"{r.runtime_s:.1f} s {r.info['types']}", flush=True)
    print()
    print("| room | budget | status | coverage | bound | s | ArUco | WhyCon | cost | columns kept |")
    print("|:-----|-------:|:-------|---------:|------:|--:|------:|-------:|-----:|-------------:|")
    for r in rows:
        print(f"| {r['scenario']} | {r['budget']:g} | {r['status']} | {100 * r['coverage']:.2f} % | {100 * r['bound']:.2f} % | "
              f"{r['seconds']:.1f} | {r['types']['aruco']} | {r['types']['whycon']} | {r['cost']:g} | "
              f"{r['columns']} / {r['candidates']} |")
    if args.json:
        write_atomic(args.json, json.dumps({"whycon_cost": args.whycon_cost, "time_limit": args.time_limit,
                                            "solver": args.solver, "hull": not args.no_hull, "rows": rows},
                                           indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
