"""Grid coverage vs fine coverage: the error the pose discretisation introduces (docs/fine_coverage.md).

    python -m benchmarks.fine_coverage [--n 1000000] [--seed 0] [--json benchmarks/fine_coverage.json]

For room 1 and room 2: the certified layouts (MILP optimal: room 1 M = 5, room 2 M = 6) and the
best layouts of docs/img (room 1 M = 10, room 2 M = 20, time-limited), each evaluated on the
scenario's pose grid and on N fresh random poses with the 95 % Wilson interval. Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import markeropt as mo
from markeropt.io.atomic import write_atomic
from markeropt.coverage.fine import fine_coverage
from markeropt.io.layout_file import read_layout

ROOT = Path(__file__).resolve().parent.parent
CASES = [("room1", 5, None), ("room2", 6, None), ("room1", 10, "docs/img/layout_room1.json"), ("room2", 20, "docs/img/layout_room2.json")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for name, M, layout in CASES:
        sc = mo.load_scenario(ROOT / "models" / f"{name}.toml")
        if layout is None:
            res = mo.solve_placement(sc, M)
            markers, status = res.markers, res.status
            source = f"solve_placement(M={M})"
        else:
            data = json.loads((ROOT / layout).read_text())
            markers, status, source = read_layout(ROOT / layout), data["status"], layout
        t = time.perf_counter()
        fine = fine_coverage(sc, markers, args.n, seed=args.seed)
        rows.append({"scenario": name, "M": M, "layout": source, "status": status, "seconds": time.perf_counter() - t,
                     **fine.to_dict()})
        print(f"# {name} M={M}: {fine} ({rows[-1]['seconds']:.1f} s)", flush=True)
    print()
    print("| room | M | layout status | grid coverage (K poses) | fine coverage, 95 % CI (N poses) | grid − fine |")
    print("|:-----|--:|:--------------|------------------------:|---------------------------------:|------------:|")
    for r in rows:
        print(f"| {r['scenario']} | {r['M']} | {r['status']} | {100 * r['grid_coverage']:.2f} % ({r['grid_poses']}) | "
              f"{100 * r['coverage']:.2f} % [{100 * r['low']:.2f}, {100 * r['high']:.2f}] ({r['n']}) | "
              f"{100 * (r['grid_coverage'] - r['coverage']):+.2f} pt |")
    if args.json:
        write_atomic(args.json, json.dumps({"n": args.n, "seed": args.seed, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
