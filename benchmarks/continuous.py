"""The continuous optimum certified (or the gap left) by refined fattened slots, against the slots.

    python -m benchmarks.continuous [--models models/room1.toml,models/room2.toml] [--M 1-20]
                                    [--time-limit 40] [--slot-time-limit 15] [--grids 0.6,0.45,0.3,0.2]
                                    [--threads 1] [--json out.json]
    python -m benchmarks.continuous --table benchmarks/continuous.json   # the markdown tables
    python -m benchmarks.continuous --M 1-10 --grids none --json benchmarks/continuous.json   # rerun rows in place

For each model and M: the MILP over the default slots (status, coverage, proven slot bound) and
``candidates="refine"`` (status, coverage, proven continuous bound, gap, rounds, stretches), each
with its own time limit; what the slot optimum loses is bracketed by [refine coverage − slot bound,
refine bound − slot coverage] (one number when both are optimal). Then, per model, how the exact
candidate set (maximal cells) grows with the pose count: the pose grid swept over ``--grids`` (m),
the other settings kept.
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


def _loss(slots: dict, refine: dict) -> tuple[float, float]:
    """What the slot optimum loses against the continuous optimum, bracketed by what is proven:
    [continuous layout − slot bound, continuous bound − slot layout]."""
    return max(0.0, refine["coverage"] - slots["bound"]), refine["bound"] - slots["coverage"]


def table(report: dict) -> str:
    """The results as the markdown tables of docs/exact.md."""
    out = ["| model | M | engine | slots (status) | refine: coverage | continuous bound | gap | status | rounds | "
           "stretches | first bound | slots lose (points) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        s, f = r["slots"], r["refine"]
        lo, hi = _loss(s, f)
        lose = f"{100 * lo:.2f}" if f["status"] == s["status"] == "optimal" else f"{100 * lo:.2f}–{100 * hi:.2f}"
        # rows before the engine was recorded were solved by branch-and-cut, the default then
        out.append(f"| {Path(r['model']).stem} | {r['M']} | {r.get('engine', 'branch-and-cut')} | "
                   f"{s['coverage']:.5f} ({s['status']}) | "
                   f"{f['coverage']:.5f} | "
                   f"{f['bound']:.5f} | {100 * f['gap']:.2f} % | {f['status']} | {f['rounds']} | {f['stretches']} | "
                   f"{f['first_bound']:.5f} | {lose} |")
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
    ap.add_argument("--time-limit", type=float, default=40.0)
    ap.add_argument("--slot-time-limit", type=float, default=15.0)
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
    report = {"time_limit": args.time_limit, "slot_time_limit": args.slot_time_limit, "rows": [], "sweep": {}}
    merge = args.grids == "none" and args.json is not None and args.json.exists()
    old = json.loads(args.json.read_text()) if merge else None
    for path in args.models.split(","):
        sc = mo.load_scenario(path)
        mo.site_of(sc).visibility  # computed once, outside the timed solves
        for M in _ms(args.M):
            row = {"model": path, "M": M, "engine": DEFAULT_SOLVER, "time_limit": args.time_limit,
                   "slot_time_limit": args.slot_time_limit}
            t = time.perf_counter()
            s = mo.solve_placement(sc, M, time_limit=args.slot_time_limit, threads=args.threads)
            # the slot layout the bound is about (the polished one may pass the slot bound)
            row["slots"] = {"status": s.status, "coverage": s.info.get("slot_coverage", s.coverage), "bound": s.bound,
                            "time_s": round(time.perf_counter() - t, 2)}
            t = time.perf_counter()
            r = mo.solve_placement(sc, M, candidates="refine", time_limit=args.time_limit, threads=args.threads)
            last = r.info["rounds"][-1]
            row["refine"] = {"status": r.status, "coverage": r.coverage, "bound": r.bound, "gap": r.gap,
                             "guarantee": r.info["guarantee"], "rounds": len(r.info["rounds"]),
                             "stretches": last["stretches"], "conflicts": last["conflicts"],
                             "first_bound": r.info["rounds"][0]["bound"], "time_s": round(time.perf_counter() - t, 2)}
            row["slot_loss"] = list(_loss(row["slots"], row["refine"]))
            print(json.dumps(row), flush=True)
            report["rows"].append(row)
        if args.grids != "none":
            report["sweep"][path] = sweep(sc, [float(g) for g in args.grids.split(",")])
        if args.json:  # after each model: a partial run still leaves its results
            write_atomic(args.json, json.dumps(_merged(old, report) if merge else report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
