"""The optimality-gap baseline: certified optima and the heuristics' gaps on small CI instances.

For every instance (a scenario in ``models/ci/`` and an M) it records the MILP's certified optimum
over the slots, and the coverage and relative gap of SA (best of ten, seed 0) and greedy + swap.
``tests/test_gap_regression.py`` re-solves them and fails when

* the MILP optimum moves by more than ``OPTIMUM_TOL`` (coverage), or is no longer certified optimal;
* the MILP's proven bound is below its coverage, differs from it on a record marked optimal (beyond
  the relative ``mip_rel_gap`` of 1e-6), or is below the brute-force optimum over the slots (computed
  independently of the MILP and of the kernel, from the whole-marker test ``mo.sees_marker`` at
  every slot, for M ≤ ``BRUTE_MAX_M``);
* the MILP becomes much slower: wall time above ``SLOWDOWN`` × the recorded time (at least
  ``RUNTIME_FLOOR_S``, the machines are noisy), or branch-and-cut nodes above ``SLOWDOWN`` × the
  recorded count (at least ``NODE_FLOOR``);
* SA's or greedy's gap grows past the recorded gap plus ``GAP_MARGIN``.

The gap is (optimum − heuristic) / optimum against the *slot* optimum. SA searches continuous
positions, so its gap can be negative (it beat the discretisation); see docs/sa.md.

The instances are solved in the scenarios' own marker model — the default, ``visibility = "whole"``
with ``install_tolerance_m = 0.01`` (docs/marker_model.md) — so the recorded optima are those of the
whole-marker model, not the paper's point markers (``mo.paper_model``).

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
BOUND_RTOL = 1e-6  # the MILP's mip_rel_gap: an optimal record's bound may exceed its coverage by this
BRUTE_MAX_M = 3  # brute force over all slot subsets up to this M (C(80, 3) ≈ 82 000 layouts)
SLOWDOWN = 5.0  # wall time or nodes may grow by this factor before it counts as a regression
RUNTIME_FLOOR_S = 1.0  # … of at least this many seconds (sub-second runs are mostly noise)
NODE_FLOOR = 20  # … of at least this many nodes


def brute_force_optimum(sc: mo.Scenario, M: int) -> float | None:
    """The best coverage of any M slots, by enumerating every subset; None when M > BRUTE_MAX_M or
    some slots conflict (the enumeration knows no spacing rule).

    Independent of the MILP and of the interval kernel: the pose × slot matrix is
    :func:`mo.sees_marker <markeropt.coverage.sampled.sees_marker>` at the slots — the scenario's own
    marker model (the default: the whole marker, ``[markers] visibility = "whole"``), sampled along
    each marker's span by the literal point test — not the kernel's :func:`coverage_matrix` nor the
    reduced covering model; it sums pose weights. For M = 3 it fixes the first slot and takes the
    best pair over the poses that slot leaves uncovered: w(A_i ∪ A_j ∪ A_k) = w(A_i) + w'(A_j ∪ A_k)
    with w' = w · [pose not seen by i].
    """
    from markeropt.candidates.candidates import slot_candidates

    if M > BRUTE_MAX_M or len(slot_candidates(sc).conflicts):
        return None
    site = mo.site_of(sc)
    A = np.asarray(mo.sees_marker(sc, site.slots.face, site.slots.offset), dtype=bool)
    w = np.asarray(site.poses.weight, dtype=float)
    total = float(w.sum())
    n = A.shape[1]
    if M >= n:
        return float(w[A.any(axis=1)].sum()) / total
    Af = A.astype(float)

    def best_pair(wr):  # max over j < k of wr(A_j ∪ A_k), and over single slots
        single = wr @ Af
        both = Af.T @ (wr[:, None] * Af)
        union = single[:, None] + single[None, :] - both
        iu = np.triu_indices(n, 1)
        return max(float(union[iu].max()) if len(iu[0]) else 0.0, float(single.max()))

    if M == 1:
        best = float((w @ Af).max())
    elif M == 2:
        best = best_pair(w)
    else:
        best = max(float(w @ Af[:, i]) + best_pair(w * ~A[:, i]) for i in range(n))
    return best / total


def solve_instance(sc: mo.Scenario, M: int) -> dict:
    """Solve one instance with the MILP, SA and greedy; the record that baseline.json stores."""
    milp = mo.solve_placement(sc, M, polish=False, **MILP_OPTIONS)  # the certified slot optimum, not polished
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
        "milp_nodes": int(milp.nodes or 0),
        "brute_force_optimum": brute_force_optimum(sc, M),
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
    cov, bound = new["milp_coverage"], new["milp_bound"]
    if bound is None or not bound >= cov - OPTIMUM_TOL:
        problems.append(f"{where}: the MILP's bound {bound!r} is below its coverage {cov!r}")
    elif new["milp_status"] == "optimal" and bound > cov * (1 + BOUND_RTOL) + OPTIMUM_TOL:
        problems.append(f"{where}: the MILP claims optimal but its bound {bound!r} exceeds its coverage {cov!r} "
                        f"by more than the relative gap {BOUND_RTOL:g}")
    for rec, label in ((new, "fresh"), (old, "recorded")):
        brute = rec.get("brute_force_optimum")
        if brute is None:
            continue
        if bound is not None and bound < brute - OPTIMUM_TOL:
            problems.append(f"{where}: the MILP's bound {bound!r} is below the {label} brute-force optimum {brute!r}")
        if new["milp_status"] == "optimal" and abs(cov - brute) > OPTIMUM_TOL:
            problems.append(f"{where}: the certified optimum {cov!r} is not the {label} brute-force optimum {brute!r}")
    if "milp_runtime_s" in old:
        allowed = SLOWDOWN * max(old["milp_runtime_s"], RUNTIME_FLOOR_S)
        if new["milp_runtime_s"] > allowed:
            problems.append(f"{where}: the MILP took {new['milp_runtime_s']:.2f} s, recorded {old['milp_runtime_s']:.2f} s "
                            f"(allowed: {allowed:.2f} s)")
    if "milp_nodes" in old:
        allowed = SLOWDOWN * max(old["milp_nodes"], NODE_FLOOR)
        if new["milp_nodes"] > allowed:
            problems.append(f"{where}: the MILP needed {new['milp_nodes']} nodes, recorded {old['milp_nodes']} "
                            f"(allowed: {allowed:.0f})")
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
            "bound_rtol": BOUND_RTOL,
            "slowdown": SLOWDOWN,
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
