"""A cut pool across M against separate solves, side by side in one run (docs/placement.md, "Sweeps").

    python -m benchmarks.cut_pool --room room2 --M 1:6 --time-limit 60

Both sweeps solve the same slot model for every M with the default MILP (``polish=False``: only the
certified slot layouts are compared); the site (visibility) is computed once before either is timed.
Prints per M the status, LP solves and the pool's cuts handed on, and the two totals with their ratio.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import markeropt as mo
from markeropt.placement.curve import coverage_curve

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--room", default="room2")
    ap.add_argument("--M", default="1:6", help="A:B")
    ap.add_argument("--time-limit", type=float, default=60.0)
    a = ap.parse_args(argv)
    lo, hi = map(int, a.M.split(":"))
    Ms = list(range(lo, hi + 1))
    sc = mo.load_scenario(ROOT / "models" / f"{a.room}.toml")
    mo.site_of(sc).visibility  # noqa: B018 - shared by both sweeps, not timed
    t = time.perf_counter()
    alone = [mo.solve_placement(sc, M, time_limit=a.time_limit, polish=False) for M in Ms]
    t_alone = time.perf_counter() - t
    t = time.perf_counter()
    shared = coverage_curve(sc, Ms, share_cuts=True, time_limit=a.time_limit, polish=False)
    t_shared = time.perf_counter() - t
    print(f"{a.room}, M = {a.M}, {a.time_limit:g} s each")
    print(f"{'M':>3} {'status':<11} {'LP solves':>9} | {'status':<11} {'LP solves':>9} {'pool cuts':>9}")
    for M, x, y in zip(Ms, alone, shared):
        assert abs(x.coverage - y.coverage) <= 1e-12 or x.status != "optimal" or y.status != "optimal"
        print(f"{M:3d} {x.status:<11} {x.info['lp_solves']:9d} | {y.status:<11} {y.info['lp_solves']:9d} "
              f"{y.info.get('pool_cuts', 0):9d}")
    print(f"separate solves {t_alone:.1f} s, one pool {t_shared:.1f} s: ratio {t_shared / t_alone:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
