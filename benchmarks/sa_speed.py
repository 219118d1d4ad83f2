"""How fast simulated annealing steps, and what the incremental objective saves.

For room 1 and room 2 at M = 10: microseconds per Metropolis step of ``method="sa"``, against the cost
of recounting the whole layout for each proposal (``evaluate_coverage`` of the moved layout), which is
what a non-incremental SA would pay per step.

    python -m benchmarks.sa_speed
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import markeropt as mo

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    print(f"{'room':<6} {'poses':>6} {'intervals':>9} {'SA µs/step':>10} {'full recount µs/step':>20} {'ratio':>6}")
    for room in ("room1", "room2"):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        mo.site_of(sc).visibility  # built once, shared by both measurements
        M, restarts = 10, 2
        t = time.perf_counter()
        res = mo.solve_placement(sc, M, method="sa", seed=1, restarts=restarts)
        sa_us = (time.perf_counter() - t) / sum(res.info["iterations"]) * 1e6
        rng = np.random.default_rng(0)
        markers = list(res.markers)
        n = 200
        t = time.perf_counter()
        for _ in range(n):
            i = int(rng.integers(M))
            f = int(rng.integers(len(mo.site_of(sc).faces)))
            o = float(rng.uniform(sc.markers.edge_margin_m, mo.site_of(sc).faces.length[f] - sc.markers.edge_margin_m))
            layout = [(mo.site_of(sc).faces.index(m.wall, m.face), m.offset_m) for m in markers]
            layout[i] = (f, o)
            mo.evaluate_coverage(sc, layout)
        full_us = (time.perf_counter() - t) / n * 1e6
        print(f"{room:<6} {len(mo.site_of(sc).poses):6d} {len(mo.site_of(sc).visibility):9d} {sa_us:10.1f} {full_us:20.1f} {full_us / sa_us:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
