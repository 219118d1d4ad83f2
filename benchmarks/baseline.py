"""The optimality-gap baseline: certified optima and the heuristics' gaps on small CI instances.

For every instance (a scenario in ``models/ci/`` and an M) it records the MILP's certified optimum
over the slots, and the coverage and relative gap of SA (best of ten, seed 0) and greedy + swap.
``tests/test_gap_regression.py`` re-solves them and fails when

* the MILP optimum moves by more than ``OPTIMUM_TOL`` (coverage), or is no longer certified optimal;
* SA's or greedy's gap grows past the recorded gap plus ``GAP_MARGIN``.

The gap is (optimum − heuristic) / optimum against the *slot* optimum. SA searches continuous
positions, so its gap can be negative (it beat the discretisation); see docs/sa.md.

Usage::

    python -m benchmarks.baseline            # re-solve and compare with benchmarks/baseline.json
    python -m benchmarks.baseline --update   # re-solve and overwrite it (deliberately, never in tests)
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import markeropt as mo
from markeropt.io.atomic import write_atomic

ROOT = Path(__file__).resolve().parents[1]
BASELINE = Path(__file__).with_name("baseline.json")

#: (scenario file relative to the repository, numbers of markers)
INSTANCES = (
    ("models/ci/box4x3.toml", (1, 2, 3, 4, 5)),
    ("models/ci/lroom.toml", (1, 2, 3, 4, 5, 6)),
    ("models/ci/partition.toml", (1, 2, 3, 4, 5)),
)
OPTIMUM_TOL = 1e-9  # coverage: the certified optimum may not move by more
GAP_MARGIN = 0.01  # relative gap: a heuristic may lose at most one more percent of the optimum
SA_OPTIONS = {"seed": 0, "restarts": 10}
MILP_OPTIONS = {"threads": 1, "time_limit": 120.0}


def solve_instance(sc: mo.Scenario, M: int) -> dict:
    """Solve one instance with the MILP, SA and greedy; the record that baseline.json stores."""
    milp = mo.solve_placement(sc, M, **MILP_OPTIONS)
    sa = mo.solve_placement(sc, M, method="sa", **SA_OPTIONS)
    greedy = mo.solve_placement(sc, M, method="greedy")
    opt = milp.coverage

    def gap(res):
        return (opt - res.coverage) / opt if opt > 0 else 0.0

    return {
        "scenario": sc.name,
        "M": M,
        "milp_status": milp.status,
        "milp_coverage": milp.coverage,
        "milp_covered_weight": milp.covered_weight,
        "milp_bound": milp.bound,
        "milp_runtime_s": round(milp.runtime_s, 3),
        "sa_coverage": sa.coverage,
        "sa_gap": gap(sa),
        "sa_runtime_s": round(sa.runtime_s, 3),
        "greedy_coverage": greedy.coverage,
        "greedy_gap": gap(greedy),
    }


def instances():
    """(scenario path, scenario, M) for every instance, scenarios loaded once."""
    for rel, Ms in INSTANCES:
        sc = mo.load_scenario(ROOT / rel)
        for M in Ms:
            yield rel, sc, M


def compare(new: dict, old: dict) -> list[str]:
    """What regressed between a fresh record and the recorded one; empty when nothing did."""
    where = f"{old['scenario']} M = {old['M']}"
    problems = []
    if new["milp_status"] != "optimal":
        problems.append(f"{where}: the MILP is no longer certified optimal (status {new['milp_status']!r})")
    if abs(new["milp_coverage"] - old["milp_coverage"]) > OPTIMUM_TOL:
        problems.append(f"{where}: the MILP optimum moved from {old['milp_coverage']!r} to {new['milp_coverage']!r}")
    for h in ("sa", "greedy"):
        if new[f"{h}_gap"] > old[f"{h}_gap"] + GAP_MARGIN:
            problems.append(
                f"{where}: {h}'s gap grew from {old[f'{h}_gap']:.4%} to {new[f'{h}_gap']:.4%} "
                f"(allowed: recorded + {GAP_MARGIN:.0%})"
            )
    return problems


def load_baseline(path: Path = BASELINE) -> dict:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def recorded(baseline: dict, name: str, M: int) -> dict:
    for r in baseline["instances"]:
        if r["scenario"] == name and r["M"] == M:
            return r
    raise KeyError(f"{name} M = {M} is not in the baseline: regenerate it with `python -m benchmarks.baseline --update`")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.baseline", description=__doc__.split("\n")[0])
    p.add_argument("--update", action="store_true", help=f"overwrite {BASELINE.name} with the fresh results")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    old = load_baseline() if BASELINE.exists() and not args.update else None
    problems = []
    print(f"{'scenario':<10} {'M':>2} {'status':<8} {'optimum %':>10} {'SA %':>8} {'SA gap %':>9} {'greedy gap %':>12} {'MILP s':>7} {'SA s':>6}")
    for rel, sc, M in instances():
        r = solve_instance(sc, M)
        rows.append(r)
        print(f"{r['scenario']:<10} {M:>2} {r['milp_status']:<8} {100 * r['milp_coverage']:10.4f} {100 * r['sa_coverage']:8.4f} "
              f"{100 * r['sa_gap']:9.4f} {100 * r['greedy_gap']:12.4f} {r['milp_runtime_s']:7.2f} {r['sa_runtime_s']:6.2f}", flush=True)
        if old is not None:
            problems += compare(r, recorded(old, r["scenario"], M))
    print(f"total {time.perf_counter() - t0:.1f} s")
    if args.update:
        from importlib.metadata import version

        data = {
            "generated_by": "python -m benchmarks.baseline --update",
            "optimum_tol": OPTIMUM_TOL,
            "gap_margin": GAP_MARGIN,
            "sa_options": SA_OPTIONS,
            "milp_options": MILP_OPTIONS,
            "environment": {"python": platform.python_version(), "numpy": np.__version__,
                            "highspy": version("highspy"), "markeropt": mo.__version__},
            "instances": rows,
        }
        write_atomic(BASELINE, json.dumps(data, indent=2) + "\n")
        print(f"wrote {BASELINE}")
        return 0
    for line in problems:
        print("REGRESSION:", line, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
