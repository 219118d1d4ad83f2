"""The default MILP layout (the slot optimum polished along the walls, with its bound over continuous
positions) against the slot optimum and the paper's simulated annealing, in one run (docs/exact.md).

Both are judged by the scenario's marker model (the whole marker, within the installation
tolerance, docs/marker_model.md) at the coordinates they write out (robust points).

Per model and M: ``solve_placement(sc, M, time_limit=T, threads=1)`` (the default: slots, then
polished, then the continuous bound), whose ``info["slot_coverage"]`` is the MILP's slot layout
before polishing; then SA
(``method="sa"``, the paper's continuous λ, best of ``--restarts`` seeded runs) twice: with the MILP's
wall time as its time limit (equal or less wall time) and, when that cut its runs short, with its own
default length too.

Usage::

    python -m benchmarks.polish --time-limit 30 --M 1:10 --json benchmarks/polish.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("models/room1.toml", "models/room2.toml")


def run_model(rel: str, Ms, time_limit: float, restarts: int, seed: int) -> list[dict]:
    import markeropt as mo

    sc = mo.load_scenario(ROOT / rel)
    mo.site_of(sc).visibility  # the kernel once, outside every timed solve
    rows = []
    for M in Ms:
        r = mo.solve_placement(sc, M, time_limit=time_limit, threads=1)
        # SA's own length, cut at the MILP's wall time: equal or less wall time
        equal = mo.solve_placement(sc, M, method="sa", seed=seed, restarts=restarts, time_limit=r.runtime_s)
        cut = equal.info["time_limit_hit"]  # cut short: also the runs at their own length
        own = mo.solve_placement(sc, M, method="sa", seed=seed, restarts=restarts) if cut else equal
        rows.append({"model": sc.name, "M": M, "status": r.status, "bound_scope": r.bound_scope,
                     "slot_status": r.info["slot_status"], "slot_coverage": r.info["slot_coverage"],
                     "polished": r.coverage, "slot_bound": r.info["slot_bound"], "bound": r.bound,
                     "gap": r.gap, "moved": r.info["polish"]["moved"], "polish_s": r.info["polish"]["time_s"],
                     "milp_s": round(r.runtime_s, 2), "sa_equal": equal.coverage, "sa_equal_s": round(equal.runtime_s, 2), "sa_cut": bool(cut),
                     "sa_own": own.coverage, "sa_own_s": round(own.runtime_s, 2)})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def table(rows) -> str:
    head = ("| model | M | slots (status) | slot bound | polished (default) | continuous bound | status | MILP s "
            "| SA ≤ MILP time | SA s | SA own | SA own s | polished − best SA (points) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        best_sa = max(r["sa_equal"], r["sa_own"])
        lines.append(f"| {r['model']} | {r['M']} | {r['slot_coverage']:.5f} ({r['slot_status']}) | {r['slot_bound']:.5f} "
                     f"| {r['polished']:.5f} | {r['bound']:.5f} | {r['status']} | {r['milp_s']:.1f} | {r['sa_equal']:.5f} "
                     f"| {r['sa_equal_s']:.1f} | {r['sa_own']:.5f} | {r['sa_own_s']:.1f} | {100 * (r['polished'] - best_sa):+.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.polish", description=__doc__.split("\n")[0])
    p.add_argument("--time-limit", type=float, default=30.0)
    p.add_argument("--M", default="1:10", help="a range lo:hi (inclusive)")
    p.add_argument("--restarts", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2, help="one model per worker process")
    p.add_argument("--json", default=None)
    p.add_argument("--table", default=None, metavar="JSON", help="print the table of an earlier --json run")
    args = p.parse_args(argv)
    if args.table:
        print(table(json.loads(Path(args.table).read_text())["rows"]))
        return 0
    lo, hi = (int(v) for v in args.M.split(":"))
    Ms = list(range(lo, hi + 1))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as ex:
        parts = list(ex.map(run_model, MODELS, [Ms] * len(MODELS), [args.time_limit] * len(MODELS),
                            [args.restarts] * len(MODELS), [args.seed] * len(MODELS)))
    rows = [r for part in parts for r in part]
    print(table(rows))
    total = time.perf_counter() - t0
    print(f"total {total:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "total_s": round(total, 1), "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
