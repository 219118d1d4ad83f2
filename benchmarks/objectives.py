"""The objectives beyond eq. 13 on a bundled room: what gets certified, how fast (docs/objectives.md).

    python -m benchmarks.objectives [--scenario models/room1.toml] [--time-limit 60] [--json out.json]

Rows: coverage by ≥ 2 and ≥ 3 markers for a few M, the weighted and lexicographic objectives, the
fewest markers for targets 0.5 / 0.7 / 0.8 (and 0.5 by ≥ 2 markers), each with status, value, proven
bound and seconds; plus plain 1-coverage at the same M for comparison (same run, same time limit).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import markeropt as mo

ROOT = Path(__file__).resolve().parent.parent

CASES = [
    ("coverage", {"M": 4}), ("coverage", {"M": 6}),
    ("coverage>=2", {"M": 4, "min_views": 2}), ("coverage>=2", {"M": 6, "min_views": 2}),
    ("coverage>=2", {"M": 8, "min_views": 2}), ("coverage>=3", {"M": 6, "min_views": 3}),
    ("weighted λ=1", {"M": 6, "min_views": 2, "objective": "weighted"}),
    ("lexicographic", {"M": 4, "min_views": 2, "objective": "lexicographic"}),
    ("lexicographic", {"M": 6, "min_views": 2, "objective": "lexicographic"}),
    ("min markers", {"target_coverage": 0.5}), ("min markers", {"target_coverage": 0.7}),
    ("min markers", {"target_coverage": 0.8}), ("min markers ≥2", {"target_coverage": 0.5, "min_views": 2}),
]


def run(sc, kw, time_limit):
    t = time.perf_counter()
    r = mo.solve_placement(sc, time_limit=time_limit, **kw)
    return {"case": kw, "objective": r.objective, "status": r.status, "M": r.M, "value": r.coverage, "bound": r.bound,
            "coverage_by_views": r.info.get("coverage_by_views"), "time_s": time.perf_counter() - t,
            "stage1": r.info.get("stage1", {}).get("status"), "message": r.message}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "models" / "room1.toml"))
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    sc = mo.load_scenario(args.scenario)
    mo.site_of(sc).visibility  # noqa: B018 — not timed
    rows = []
    print(f"{sc.name}: {len(mo.site_of(sc).poses)} poses, {len(mo.site_of(sc).slots)} slots, time limit {args.time_limit:g} s per solve")
    print(f"{'case':<16} {'M':>3} {'status':<11} {'value %':>9} {'bound':>9} {'cov≥1 %':>8} {'cov≥2 %':>8} {'cov≥3 %':>8} {'s':>6}")
    for name, kw in CASES:
        r = run(sc, kw, args.time_limit)
        rows.append(r)
        cv = r["coverage_by_views"] or {}
        b = "—" if r["bound"] is None else (f"≥ {r['bound']:g}" if r["objective"] == "min_markers" else f"{100 * r['bound']:.3f}")
        label = name + (f" {100 * kw['target_coverage']:g}%" if "target_coverage" in kw else "")
        print(f"{label:<16} {r['M']:3d} {r['status']:<11} {100 * r['value']:9.3f} {b:>9} "
              + " ".join(f"{100 * cv[k]:8.3f}" if k in cv else f"{'':8}" for k in (1, 2, 3)) + f" {r['time_s']:6.1f}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"scenario": sc.name, "time_limit": args.time_limit, "rows": rows}, indent=1,
                                              default=str) + "\n")


if __name__ == "__main__":
    main()
