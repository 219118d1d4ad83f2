"""Time to certify: markeropt's MILP pipeline vs the textbook model, side by side on the same instance.

    python -m benchmarks.milp [--rooms room1,room2] [--M 1:20] [--time-limit 60] [--json out.json]

Textbook: the covering model of paper eqs. 12–13 over the slots exactly as written — one row per
pose, no reductions, no start — handed to HiGHS's MIP solver. markeropt: ``solve_placement``
(exact reductions, greedy + swap start, multi-cut branch-and-Benders-cut with HiGHS node LPs).
Both get the same time limit and gap tolerance (1e-6) in the same run. Printed per M: status,
coverage, proven bound, seconds, and the speed ratio where both certify. Targets (issue 3): every
M = 1..20 certified in ≤ 60 s per solve, ≥ 10× faster than textbook wherever textbook finishes.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.highs import solve_cover_highs

ROOT = Path(__file__).resolve().parent.parent


def textbook(sc, M, time_limit):
    model = reduce_cover(slot_candidates(sc), aggregate=False, dominance=False)
    out = solve_cover_highs(model, M, start=None, time_limit=time_limit, mip_rel_gap=1e-6)
    return {"status": out.status, "coverage": out.objective / model.total_weight,
            "bound": min(1.0, out.bound / model.total_weight), "time_s": out.runtime_s}


def ours(sc, M, time_limit):
    import time

    t = time.perf_counter()
    r = mo.solve_placement(sc, M, time_limit=time_limit)
    return {"status": r.status, "coverage": r.coverage, "bound": r.bound, "time_s": time.perf_counter() - t,
            "nodes": r.nodes, "certificate": r.info["solver"]}


def parse_m(text):
    a, _, b = text.partition(":")
    return list(range(int(a), int(b) + 1)) if b else [int(v) for v in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", default="room1,room2")
    ap.add_argument("--M", default="1:20")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'room':<6} {'M':>2} | {'textbook':<10} {'cov %':>7} {'bound %':>7} {'s':>6} | {'markeropt':<10} {'cov %':>7} "
          f"{'bound %':>7} {'s':>6} {'by':<14} | ratio")
    for room in args.rooms.split(","):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        for M in parse_m(args.M):
            t, o = textbook(sc, M, args.time_limit), ours(sc, M, args.time_limit)
            both = t["status"] == o["status"] == "optimal"
            ratio = t["time_s"] / o["time_s"] if both else None
            rows.append({"room": room, "M": M, "textbook": t, "markeropt": o, "ratio": ratio})
            r = f"{ratio:6.1f}×" if ratio else ("  ≥ %.1f×" % (t["time_s"] / o["time_s"]) if o["status"] == "optimal" else "    —")
            print(f"{room:<6} {M:2d} | {t['status']:<10} {100 * t['coverage']:7.3f} {100 * t['bound']:7.3f} {t['time_s']:6.1f} | "
                  f"{o['status']:<10} {100 * o['coverage']:7.3f} {100 * o['bound']:7.3f} {o['time_s']:6.1f} {o['certificate']:<14} | {r}",
                  flush=True)
    ok = [r for r in rows if r["markeropt"]["status"] == "optimal" and r["markeropt"]["time_s"] <= args.time_limit]
    print(f"\ncertified within {args.time_limit:g} s: {len(ok)} of {len(rows)} solves")
    for r in rows:
        if r not in ok:
            o = r["markeropt"]
            print(f"  missed: {r['room']} M = {r['M']}: {o['status']}, gap {100 * (o['bound'] - o['coverage']) / o['coverage']:.3f} % after {o['time_s']:.0f} s")
    ratios = [r["ratio"] for r in rows if r["ratio"]]
    if ratios:
        print(f"speed ratio where both certify: min {min(ratios):.1f}×, max {max(ratios):.1f}× (target ≥ 10×)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
