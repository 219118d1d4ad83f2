"""Visibility benchmark (issue: core): the interval kernel vs a per-slot evaluation of the three rules.

    python -m benchmarks.visibility [models/room1.toml models/room2.toml ...]

For each scenario, in the same run: the time to build the sparse pose × slot coverage matrix with
the exact interval kernel, and with the straightforward baseline — the point test of docs/reference/visibility.md
(``markeropt.site.visibility.sees``) evaluated slot by slot, vectorised over poses and walls — plus peak
Python memory of each (tracemalloc), pose × face pairs per second, and the ratio. Both matrices are
compared entry by entry. Targets: room 2's matrix in under 2 s, ≥ 20× faster than the baseline.
"""
from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import markeropt as mo
from markeropt.coverage.evaluate import coverage_matrix, slot_runs
from markeropt.site.visibility import seen_intervals, sees

ROOT = Path(__file__).resolve().parent.parent


def kernel_matrix(sc):
    return coverage_matrix(sc, slot_runs(sc, seen_intervals(sc)))


def baseline_matrix(sc):
    s = mo.site_of(sc).slots
    cols = []
    for i in range(len(s)):  # one slot at a time: the per-slot evaluation
        cols.append(sp.csc_matrix(sees(sc, s.xy[i : i + 1], s.normal[i : i + 1], s.wall[i : i + 1]).astype(np.int8)))
    return sp.hstack(cols).tocsr()


def measure(fn, sc):
    tracemalloc.start()
    t = time.perf_counter()
    out = fn(sc)
    dt = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, peak


def main(paths) -> None:
    print(f"{'scenario':<10} {'poses':>7} {'faces':>5} {'slots':>5} {'kernel s':>9} {'baseline s':>11} {'ratio':>7} "
          f"{'pose·face/s':>12} {'kernel MB':>9} {'base MB':>8} {'differ':>7}")
    for p in paths:
        sc = mo.load_scenario(p)
        mo.site_of(sc).poses  # noqa: B018 — pose generation is not part of either timing
        A, tk, mk = measure(kernel_matrix, sc)
        B, tb, mb = measure(baseline_matrix, sc)
        differ = int((A != B).nnz)
        rate = len(mo.site_of(sc).poses) * len(mo.site_of(sc).faces) / tk
        print(f"{sc.name:<10} {len(mo.site_of(sc).poses):7d} {len(mo.site_of(sc).faces):5d} {len(mo.site_of(sc).slots):5d} {tk:9.3f} {tb:11.2f} {tb / tk:7.1f} "
              f"{rate:12.3g} {mk / 2**20:9.1f} {mb / 2**20:8.1f} {differ:7d}")
        if sc.name == "room2":
            print(f"  target: room2 < 2 s: {'met' if tk < 2 else 'MISSED'} ({tk:.3f} s); ≥ 20× baseline: "
                  f"{'met' if tb / tk >= 20 else 'MISSED'} ({tb / tk:.1f}×)")


if __name__ == "__main__":
    main(sys.argv[1:] or [ROOT / "models" / "room1.toml", ROOT / "models" / "room2.toml"])
