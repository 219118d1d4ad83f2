"""Exact candidates vs slots: how many candidates the arrangement keeps, and what the slots lose.

    python -m benchmarks.exact_candidates [--models models/room1.toml,models/room2.toml] [--M 1,2,3]
                                          [--time-limit 300] [--json out.json]

For each model: the number of seen intervals, slots and exact candidates (maximal cells, one each)
with their conflicting pairs, the time to build them; then for each M the MILP optimum over the
slots and over the exact candidates (status, coverage, bound, seconds), whether the result carries
the continuous guarantee (M = 1 or no conflicts among the candidates, docs/exact.md), and the
coverage of the slot optimum after ``polish_layout``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import markeropt as mo
from markeropt.candidates.exact import exact_candidates, polish_layout
from markeropt.io.atomic import write_atomic
from markeropt.coverage.evaluate import evaluate_coverage


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="models/room1.toml,models/room2.toml")
    ap.add_argument("--M", default="1,2,3")
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for path in args.models.split(","):
        sc = mo.load_scenario(path)
        t = time.perf_counter()
        iv = mo.site_of(sc).visibility
        t_vis = time.perf_counter() - t
        t = time.perf_counter()
        cand = exact_candidates(sc)
        t_cand = time.perf_counter() - t
        head = {"model": path, "poses": mo.site_of(sc).poses.weight.size, "intervals": len(iv), "slots": len(mo.site_of(sc).slots),
                "exact_candidates": len(cand), "exact_conflicts": len(cand.conflicts),
                "visibility_s": round(t_vis, 3), "exact_build_s": round(t_cand, 3)}
        print(json.dumps(head), flush=True)
        for M in map(int, args.M.split(",")):
            row = dict(head, M=M)
            for kind in ("slots", "exact"):
                t = time.perf_counter()
                r = mo.solve_placement(sc, M, candidates=kind, time_limit=args.time_limit)
                row[kind] = {"status": r.status, "coverage": r.coverage, "bound": r.bound,
                             "time_s": round(time.perf_counter() - t, 2)}
                if kind == "slots":  # the slot optimum, polished over continuous positions
                    t = time.perf_counter()
                    row["slots"]["polished"] = evaluate_coverage(sc, polish_layout(sc, r.markers))
                    row["slots"]["polish_s"] = round(time.perf_counter() - t, 3)
            print(json.dumps({k: row[k] for k in ("model", "M", "slots", "exact")}), flush=True)
            rows.append(row)
    if args.json:
        write_atomic(args.json, json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
