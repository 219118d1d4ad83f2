"""CI regression on the optimality gap: re-solve the instances of benchmarks/baseline.json.

Fails when the certified MILP optimum moves by more than 1e-9 (coverage) or is no longer certified,
or when SA's (or greedy's) gap to it grows past the recorded gap plus the stated margin
(``benchmarks.baseline.GAP_MARGIN``). The baseline is regenerated only by
``python -m benchmarks.baseline --update``, never here.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import baseline

ROOT = Path(__file__).resolve().parents[1]

RECORD = baseline.load_baseline()
CASES = [(rel, M) for rel, Ms in baseline.INSTANCES for M in Ms]


@pytest.fixture(scope="module")
def scenarios():
    import markeropt as mo

    return {rel: mo.load_scenario(ROOT / rel) for rel, _ in baseline.INSTANCES}


def test_baseline_covers_every_instance():
    names = {(r["scenario"], r["M"]) for r in RECORD["instances"]}
    assert len(names) == len(CASES) == len(RECORD["instances"])
    assert RECORD["gap_margin"] == baseline.GAP_MARGIN and RECORD["optimum_tol"] == baseline.OPTIMUM_TOL
    assert all(r["milp_status"] == "optimal" for r in RECORD["instances"]), "the baseline itself must be certified"


@pytest.mark.parametrize("rel, M", CASES, ids=[f"{Path(r).stem}-M{M}" for r, M in CASES])
def test_optimum_and_gaps_hold(scenarios, rel, M):
    sc = scenarios[rel]
    new = baseline.solve_instance(sc, M)
    problems = baseline.compare(new, baseline.recorded(RECORD, sc.name, M))
    assert not problems, "\n".join(problems)


def test_compare_flags_each_kind_of_regression():
    old = RECORD["instances"][0]
    assert baseline.compare(dict(old), old) == []
    moved = {**old, "milp_coverage": old["milp_coverage"] + 2e-9}
    assert "optimum moved" in baseline.compare(moved, old)[0]
    lost = {**old, "milp_status": "time_limit"}
    assert "no longer certified" in baseline.compare(lost, old)[0]
    worse = {**old, "sa_gap": old["sa_gap"] + baseline.GAP_MARGIN + 1e-6}
    assert "sa's gap grew" in baseline.compare(worse, old)[0]
    within = {**old, "sa_gap": old["sa_gap"] + 0.5 * baseline.GAP_MARGIN}
    assert baseline.compare(within, old) == []
