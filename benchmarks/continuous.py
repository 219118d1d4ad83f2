"""The default path's certificate, measured: the slot certificate and the bound over continuous positions.

    python -m benchmarks.continuous [--models models/room1.toml,models/room2.toml] [--M 1-20]
                                    [--time-limit 60] [--grids 0.6,0.45,0.3,0.2]
                                    [--threads 1] [--json out.json]
    python -m benchmarks.continuous --table benchmarks/continuous.json   # the markdown tables
    python -m benchmarks.continuous --M 1-10 --grids none --json benchmarks/continuous.json   # rerun rows in place

For each model and M, one ``solve_placement`` (the default path: the slot MILP with half the time
limit, the polish, then the continuous bound of markeropt/placement/continuous.py with the rest):
the slot certificate (status, coverage, proven slot bound), the layout printed, its bound over
continuous positions and the gap, and the route's figures (the Lagrangian bound from the LP duals,
the LP's time, the cell columns left by reduced-cost fixing, the engine's status). Then, per model,
how the exact candidate set (maximal cells) grows with the pose count: the pose grid swept over
``--grids`` (m), the other settings kept.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import markeropt as mo
from markeropt.candidates.exact import exact_candidates
from markeropt.io.atomic import write_atomic
from markeropt.placement.options import DEFAULT_SOLVER


def _ms(text: str) -> list[int]:
    if "-" in text:
        a, b = map(int, text.split("-"))
        return list(range(a, b + 1))
    return [int(x) for x in text.split(",")]


def sweep(sc, grids) -> list[dict]:
    """Poses, seen intervals, exact candidates and their conflicts as the pose grid gets finer."""
    out = []
    for g in grids:
        s = dataclasses.replace(sc, pose_settings=dataclasses.replace(sc.pose_settings, grid_m=float(g)))
        t = time.perf_counter()
        iv = mo.site_of(s).visibility
        t_vis = time.perf_counter() - t
        t = time.perf_counter()
        cand = exact_candidates(s)
        out.append({"grid_m": g, "poses": len(mo.site_of(s).poses.weight), "intervals": len(iv), "slots": len(mo.site_of(s).slots),
                    "exact_candidates": len(cand), "exact_conflicts": len(cand.conflicts),
                    "visibility_s": round(t_vis, 2), "exact_build_s": round(time.perf_counter() - t, 3)})
        print(json.dumps(out[-1]), flush=True)
    return out


def table(report: dict) -> str:
    """The results as the markdown tables of docs/exact.md."""
    out = ["| model | M | slots: coverage (status) | slot bound | printed | continuous bound | gap | status | "
           "Lagrangian bound | LP s | cells kept | time s |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        s, c = r["slots"], r["continuous"]
        out.append(f"| {Path(r['model']).stem} | {r['M']} | {s['coverage']:.5f} ({s['status']}) | {s['bound']:.5f} | "
                   f"{c['coverage']:.5f} | {c['bound']:.5f} | {100 * c['gap']:.3f} % | {c['status']} | "
                   f"{c['lagrangian_bound']:.5f} | {c['lp_time_s']:.1f} | {c['kept_columns']} of {c['cells']} | "
                   f"{r['time_s']:.1f} |")
    if report["sweep"]:
        out += ["", "| model | pose grid (m) | poses | seen intervals | slots | exact candidates | conflicting pairs |",
                "|---|---|---|---|---|---|---|"]
    for model, rows in report["sweep"].items():
        for r in rows:
            out.append(f"| {Path(model).stem} | {r['grid_m']} | {r['poses']} | {r['intervals']} | {r['slots']} | "
                       f"{r['exact_candidates']} | {r['exact_conflicts']} |")
    return "\n".join(out)


def _merged(old: dict, new: dict) -> dict:
    """``old`` with the rows of ``new`` in place of its rows of the same (model, M); its sweep kept."""
    done = {(r["model"], r["M"]) for r in new["rows"]}
    rows = [r for r in old["rows"] if (r["model"], r["M"]) not in done] + new["rows"]
    order = {m: i for i, m in enumerate(dict.fromkeys(r["model"] for r in old["rows"] + new["rows"]))}
    rows.sort(key=lambda r: (order[r["model"]], r["M"]))
    return {**old, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="models/room1.toml,models/room2.toml")
    ap.add_argument("--M", default="1-20")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--grids", default="0.6,0.45,0.3,0.2",
                    help="pose grids of the candidate-count sweep; 'none': no sweep, and with --json the rows run "
                         "replace those of the file (same model and M), its sweep kept")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--table", type=Path, default=None, help="print the tables of a saved --json run and exit")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(args.table.read_text())))
        return 0
    report = {"time_limit": args.time_limit, "rows": [], "sweep": {}}
    merge = args.grids == "none" and args.json is not None and args.json.exists()
    old = json.loads(args.json.read_text()) if merge else None
    for path in args.models.split(","):
        sc = mo.load_scenario(path)
        mo.site_of(sc).visibility  # computed once, outside the timed solves
        for M in _ms(args.M):
            t = time.perf_counter()
            r = mo.solve_placement(sc, M, time_limit=args.time_limit, threads=args.threads)
            c = r.info["continuous"]
            row = {"model": path, "M": M, "engine": DEFAULT_SOLVER, "time_limit": args.time_limit,
                   "slots": {"status": r.info["slot_status"], "coverage": r.info["slot_coverage"],
                             "bound": r.info["slot_bound"]},
                   "continuous": {"status": r.status, "coverage": r.coverage, "bound": r.bound, "gap": r.gap,
                                  "lagrangian_bound": c["lagrangian_bound"], "lp_time_s": c["lp_time_s"],
                                  "kept_columns": c["kept_columns"], "cells": c["cells"],
                                  "engine_status": c.get("engine_status")},
                   "time_s": round(time.perf_counter() - t, 2)}
            print(json.dumps(row), flush=True)
            report["rows"].append(row)
        if args.grids != "none":
            report["sweep"][path] = sweep(sc, [float(g) for g in args.grids.split(",")])
        if args.json:  # after each model: a partial run still leaves its results
            write_atomic(args.json, json.dumps(_merged(old, report) if merge else report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
