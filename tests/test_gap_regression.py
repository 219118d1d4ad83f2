"""CI regression on the optimality gap: re-solve the instances of benchmarks/baseline.json.

Fails when the certified MILP optimum moves by more than 1e-9 (coverage) or is no longer certified,
when its bound is below its coverage, differs from it on an optimal record, or is below the
brute-force optimum over the slots (M ≤ 3, enumerated independently of the MILP and of the kernel,
from the default whole-marker model's ``mo.sees_marker``), when the MILP is
more than ``SLOWDOWN`` × slower (wall time or nodes, with floors for noise), or when SA's (or
greedy's) gap to it grows past the recorded gap plus the stated margin
(``benchmarks.baseline.GAP_MARGIN``). The baseline is regenerated only by
``python -m benchmarks.baseline --update``, never here.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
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
    assert RECORD["slowdown"] == baseline.SLOWDOWN and RECORD["bound_rtol"] == baseline.BOUND_RTOL


@pytest.mark.slow
def test_the_recorded_optima_are_the_brute_force_optima():
    """Every number in baseline.json was the code's own output; this side is not. For each record
    with M ≤ BRUTE_MAX_M, the recorded brute-force optimum equals a fresh enumeration and the recorded
    certified optimum and bound. Catches: a baseline regenerated from a MILP that returns a wrong
    "optimal" layout (e.g. a branch-and-cut that prunes the best node), and a brute force that
    silently stopped being computed (``brute_force_optimum`` returning None)."""
    import markeropt as mo

    checked = 0
    for rel, Ms in baseline.INSTANCES:
        sc = mo.load_scenario(ROOT / rel)
        for M in Ms:
            r = baseline.recorded(RECORD, sc.name, M)
            if M > baseline.BRUTE_MAX_M:
                assert r["brute_force_optimum"] is None
                continue
            fresh = baseline.brute_force_optimum(sc, M)
            assert fresh == pytest.approx(r["brute_force_optimum"], abs=1e-12)
            assert r["milp_coverage"] == pytest.approx(fresh, abs=1e-12)
            assert r["milp_bound"] == pytest.approx(fresh, rel=baseline.BOUND_RTOL)
            checked += 1
    assert checked == 9


def test_brute_force_is_the_best_subset_on_a_hand_made_matrix(monkeypatch):
    """The enumeration itself, on a matrix whose optimum is known by hand: 4 slots, 6 poses with
    weights. Catches: the M = 3 decomposition using w instead of the uncovered weight w' (it would
    count pose 0 twice: 11/9 instead of 8/9), the union without its intersection term (M = 2 gives
    8/9), and conflicting slots enumerated as if free."""
    import markeropt.candidates.candidates as cand

    A = np.array([[1, 1, 0, 0],
                  [1, 0, 0, 0],
                  [0, 1, 0, 0],
                  [0, 0, 1, 0],
                  [0, 0, 1, 1],
                  [0, 0, 0, 1]], dtype=float)
    w = np.array([3.0, 1.0, 1.0, 2.0, 1.0, 1.0])  # total 9

    class _Site:
        class poses:
            weight = w

        class slots:
            face = np.zeros(4, dtype=np.int64)
            offset = np.arange(4.0)

    class _Cand:
        conflicts = np.zeros((0, 2))

    def sees_marker(sc, face, offset):  # the whole-marker test at the four slots: the matrix above
        assert list(offset) == [0.0, 1.0, 2.0, 3.0]
        return A.astype(bool)

    monkeypatch.setattr(baseline.mo, "sees_marker", sees_marker)
    monkeypatch.setattr(cand, "slot_candidates", lambda sc: _Cand())
    monkeypatch.setattr(baseline.mo, "site_of", lambda sc: _Site())
    # by hand: slot 0 sees poses {0, 1} (weight 4), 1 {0, 2} (4), 2 {3, 4} (3), 3 {4, 5} (2);
    # M = 1 → 4; M = 2 → {0, 2} = 7 ({0, 1} = 5 only); M = 3 → {0, 1, 2} = {0, 2, 3} = 8
    got = [baseline.brute_force_optimum(object(), M) for M in (1, 2, 3)]
    assert got == pytest.approx([4 / 9, 7 / 9, 8 / 9])
    _Cand.conflicts = np.array([[0, 1]])
    assert baseline.brute_force_optimum(object(), 2) is None  # conflicts: not enumerated


def test_the_brute_force_counts_whole_markers(scenarios):
    """The brute force's matrix is the default marker model's (``visibility = "whole"``, docs/marker_model.md),
    computed apart from the kernel: ``mo.sees_marker`` at every slot (41 points along each marker's
    span, each by the literal point test). On the CI instances it equals the kernel's eroded
    coverage matrix entry for entry, and it is strictly below the paper's point model (the centre
    alone, ``mo.paper_model``): a whole marker is seen from a subset of the poses that see its centre.
    Catches: a brute force (or a baseline) computed in the point model, and a kernel whose erosion
    disagrees with sampling."""
    import markeropt as mo
    from markeropt.coverage.evaluate import coverage_matrix

    for rel, sc in scenarios.items():
        assert sc.markers.visibility == "whole" and sc.markers.install_tolerance_m == 0.01, rel
        slots = mo.site_of(sc).slots
        whole = mo.sees_marker(sc, slots.face, slots.offset)
        np.testing.assert_array_equal(whole, coverage_matrix(sc).toarray().astype(bool), err_msg=rel)
        point = coverage_matrix(mo.paper_model(sc)).toarray().astype(bool)
        assert np.all(whole <= point) and whole.sum() < point.sum(), rel
    # and so the recorded optima are the whole model's, below the paper model's on every instance
    for rel, Ms in baseline.INSTANCES:
        sc = scenarios[rel]
        paper = mo.paper_model(sc)
        for M in Ms:
            if M <= baseline.BRUTE_MAX_M:
                r = baseline.recorded(RECORD, sc.name, M)
                assert 0 < r["brute_force_optimum"] < baseline.brute_force_optimum(paper, M), (rel, M)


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


def _flag(new, old, text):
    problems = baseline.compare(new, old)
    assert len(problems) == 1 and text in problems[0], problems
    return problems[0]


def test_compare_flags_the_greedy_gap():
    """The greedy branch of the loop over heuristics. Catches: ``for h in ("sa",)`` (greedy never
    compared) and the margin applied as a factor."""
    old = next(r for r in RECORD["instances"] if r["greedy_gap"] > 0)
    _flag({**old, "greedy_gap": old["greedy_gap"] + baseline.GAP_MARGIN + 1e-6}, old, "greedy's gap grew")
    assert baseline.compare({**old, "greedy_gap": old["greedy_gap"] + 0.9 * baseline.GAP_MARGIN}, old) == []
    assert baseline.compare({**old, "greedy_gap": 0.0}, old) == []  # greedy got better: fine


def test_compare_flags_a_bad_bound():
    """An optimal record with bound 1.5× or 0.5× its coverage passed before. Catches: each of the
    three bound checks removed — bound below coverage, an optimal record with a gap, a bound below
    the brute-force optimum (fresh or recorded)."""
    old = next(r for r in RECORD["instances"] if r["brute_force_optimum"] is not None and r["M"] == 2)
    cov = old["milp_coverage"]
    _flag({**old, "milp_bound": 1.5 * cov}, old, "claims optimal but its bound")
    _flag({**old, "milp_bound": cov * (1 + 10 * baseline.BOUND_RTOL)}, old, "claims optimal but its bound")
    assert baseline.compare({**old, "milp_bound": cov * (1 + 0.5 * baseline.BOUND_RTOL)}, old) == []
    assert "below its coverage" in baseline.compare({**old, "milp_bound": 0.5 * cov}, old)[0]
    # a time-limited record may have a gap, but never a bound below the brute-force optimum
    limited = {**old, "milp_status": "time_limit", "milp_bound": 1.5 * cov}
    assert [p for p in baseline.compare(limited, old) if "bound" in p] == []
    # coverage and bound both wrong, agreeing with each other: only the brute force sees it
    low = cov - 0.01
    fresh = {**old, "milp_coverage": low, "milp_bound": low}
    probs = baseline.compare(fresh, {**old, "brute_force_optimum": None})
    assert any("below the fresh brute-force optimum" in p for p in probs)
    assert any("is not the fresh brute-force optimum" in p for p in probs)
    probs = baseline.compare({**fresh, "brute_force_optimum": None}, old)
    assert any("below the recorded brute-force optimum" in p for p in probs)
    _flag({**old, "milp_bound": None}, old, "below its coverage")


def test_compare_flags_a_slowdown():
    """A 5× slower MILP (wall time or nodes) fails; noise under the floors does not. Catches: the
    runtime or node check removed, or the floor applied as a cap (``min`` for ``max``)."""
    old = max(RECORD["instances"], key=lambda r: r["milp_runtime_s"])
    allowed = baseline.SLOWDOWN * max(old["milp_runtime_s"], baseline.RUNTIME_FLOOR_S)
    _flag({**old, "milp_runtime_s": allowed * 1.01}, old, "the MILP took")
    assert baseline.compare({**old, "milp_runtime_s": allowed * 0.99}, old) == []
    quick = min(RECORD["instances"], key=lambda r: r["milp_runtime_s"])
    # a 0.02 s run taking 0.5 s on a loaded machine is noise, not a regression
    assert baseline.compare({**quick, "milp_runtime_s": 0.5}, quick) == []
    nodes = baseline.SLOWDOWN * max(old["milp_nodes"], baseline.NODE_FLOOR)
    _flag({**old, "milp_nodes": int(nodes) + 1}, old, "nodes")
    assert baseline.compare({**old, "milp_nodes": int(nodes)}, old) == []
