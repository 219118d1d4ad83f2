"""Solver statuses and options, tested directly on tiny models (issue 23, items 2 and 9).

* ``solvers/highs.py`` ``map_status``: every HiGHS model status string, and the Optimal-but-gap case;
* ``solvers/benders.py`` ``branch_and_cut``: ``node_limit``, the ``progress`` callback and
  ``mip_rel_gap``, against a brute-force optimum computed from the dense 0/1 matrix (not from the
  model's own ``covered_weight``).

Each test names the mutation it catches.
"""
from __future__ import annotations

import itertools

import highspy
import numpy as np
import pytest
import scipy.sparse as sp

from markeropt.formulations.cover import CoverModel, _csr_to_runs
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.highs import map_status, solve_cover_highs

# ---------------------------------------------------------------------------------------------
# map_status

#: every status string highspy 1.x reports, and what markeropt must call it
EXPECTED = {
    "Not Set": "error",
    "Load error": "error",
    "Model error": "error",
    "Presolve error": "error",
    "Solve error": "error",
    "Postsolve error": "error",
    "Empty": "error",
    "Optimal": "optimal",
    "Infeasible": "infeasible",
    "Primal infeasible or unbounded": "infeasible",
    "Unbounded": "error",
    "Bound on objective reached": "error",
    "Target for objective reached": "error",
    "Time limit reached": "time_limit",
    "Iteration limit reached": "node_limit",
    "Unknown": "error",
    "Solution limit reached": "node_limit",
    "Interrupted by user": "interrupted",
    "Memory limit reached": "node_limit",
    "Interrupted by HiGHS": "interrupted",
}


def test_every_highs_status_string_is_mapped_deliberately():
    """A new highspy status must be added here on purpose: the table covers all of them.
    Catches: an installed highspy whose status strings changed (e.g. "Time limit reached" renamed)
    so that ``map_status`` silently falls through to "error"."""
    h = highspy.Highs()
    names = {h.modelStatusToString(s) for s in highspy.HighsModelStatus.__members__.values()}
    assert names <= set(EXPECTED), names - set(EXPECTED)


@pytest.mark.parametrize("name, want", sorted(EXPECTED.items()))
def test_map_status_of_each_highs_status(name, want):
    """Catches, e.g.: the ``"time limit" in name`` branch removed (→ node_limit, a limit but the wrong
    one), the ``infeasible`` branch moved after the catch-all, "interrupt" mapped to time_limit, or
    "Optimal" returned for any status containing "optimal"."""
    assert map_status(name, 0.0, 1e-6) == want
    # the gap matters only for "Optimal"
    assert map_status(name, float("inf"), 1e-6) == ("time_limit" if want == "optimal" else want)


@pytest.mark.parametrize("gap, want", [(0.0, "optimal"), (1e-6, "optimal"), (1e-6 + 5e-13, "optimal"),
                                       (1e-6 + 1e-11, "time_limit"), (2e-6, "time_limit"), (0.05, "time_limit"),
                                       (float("inf"), "time_limit")])
def test_optimal_with_a_gap_above_the_tolerance_is_not_optimal(gap, want):
    """HiGHS says "Optimal" but its gap exceeds mip_rel_gap (a stop on another criterion): not
    certified. Catches: ``return "optimal"`` for every "Optimal" (the false-optimal status), and the
    comparison turned to ``gap < 10 * tol``."""
    assert map_status("Optimal", gap, 1e-6) == want
    assert map_status("optimal", gap, 1e-6) == want  # case does not matter


# ---------------------------------------------------------------------------------------------
# tiny covering models with a brute-force optimum


def _model(R=40, C=12, density=0.25, seed=0, fractional=False):
    rng = np.random.default_rng(seed)
    D = rng.random((R, C)) < density
    D[np.arange(R), rng.integers(0, C, R)] = True
    w = np.where(rng.random(R) < 0.5, 1.5, 1.0) if fractional else rng.integers(1, 6, R).astype(float)
    row, first, stop = _csr_to_runs(sp.csr_matrix(D.astype(float)))
    model = CoverModel(weight=w, run_row=row, run_first=first, run_stop=stop, columns=np.arange(C),
                       conflicts=np.zeros((0, 2), np.int64), row_of_pose=np.arange(R), total_weight=float(w.sum()))
    return model, D, w


def _brute(D, w, M):
    return max(float(w[D[:, list(S)].any(axis=1)].sum()) for S in itertools.combinations(range(D.shape[1]), M))


def test_highs_run_of_a_tiny_model_is_optimal_at_the_brute_force_value():
    """The status string HiGHS really returns passes through map_status. Catches: the status read
    from the wrong place (e.g. ``h.getInfo().mip_gap`` compared in the wrong units) — "optimal" with a
    bound that is not the optimum."""
    model, D, w = _model(seed=3)
    out = solve_cover_highs(model, 3, threads=1)
    opt = _brute(D, w, 3)
    assert out.status == "optimal" and out.message == "HiGHS: Optimal"
    assert out.objective == pytest.approx(opt) and out.bound == pytest.approx(opt, rel=1e-6)


def test_highs_node_limit_is_reported_as_node_limit():
    """mip_max_nodes = 0 through highs_options: HiGHS stops on a limit. Catches: a limit stop mapped
    to "optimal" or "error"; the bound must still be ≥ the optimum."""
    model, D, w = _model(R=120, C=30, density=0.12, seed=11, fractional=True)
    M = 5
    out = solve_cover_highs(model, M, threads=1, options={"mip_max_nodes": 0, "presolve": "off",
                                                          "mip_heuristic_effort": 0.0})
    if out.status == "optimal":  # the root closed the gap: nothing to test on this platform
        pytest.skip("HiGHS solved the root node")
    assert out.status == "node_limit", out.message
    assert out.bound >= _brute(D, w, M) - 1e-9


# ---------------------------------------------------------------------------------------------
# branch_and_cut options


def test_node_limit_zero_returns_the_start_and_the_trivial_bound():
    """node_limit = 0: no node is solved; the root goes back with its bound (the total weight).
    Catches: the node-limit check removed or the root not pushed back (status "optimal" with the
    start's value as bound)."""
    model, D, w = _model(seed=5, R=60, C=14)
    M = 4
    start = np.arange(M)
    out = branch_and_cut(model, M, start=start, node_limit=0)
    assert out.status == "node_limit" and out.nodes == 0
    assert out.objective == float(w[D[:, :M].any(axis=1)].sum())
    assert out.bound == pytest.approx(float(w.sum()))


@pytest.mark.parametrize("limit", [1, 3])
def test_node_limit_stops_after_that_many_nodes_with_a_valid_bound(limit):
    """Catches: ``tree.nodes >= node_limit`` turned to ``>`` (one node too many), and a stop that
    drops the open nodes from the bound (bound below the brute-force optimum)."""
    model, D, w = _model(seed=6, R=80, C=16)
    M = 5
    opt = _brute(D, w, M)
    full = branch_and_cut(model, M, start=np.arange(M))
    assert full.status == "optimal" and full.objective == pytest.approx(opt) and full.nodes > limit
    out = branch_and_cut(model, M, start=np.arange(M), node_limit=limit)
    assert out.status == "node_limit" and out.nodes == limit
    assert out.objective <= opt + 1e-9 and out.bound >= opt - 1e-9


def test_progress_reports_a_valid_bound_and_a_growing_incumbent():
    """Reports at node 1 and every 25 nodes. Catches: the reported bound taken as the incumbent
    only (below the optimum while nodes are open), the incumbent reported as the bound's value, or
    the callback never called."""
    model, D, w = _model(seed=2, R=120, C=22, density=0.15, fractional=True)
    M = 4
    opt = _brute(D, w, M)
    seen = []
    out = branch_and_cut(model, M, start=np.arange(M), progress=seen.append, heuristic=None)
    assert out.status == "optimal" and out.objective == pytest.approx(opt)
    assert seen and seen[0]["nodes"] == 1
    assert all(set(r) == {"incumbent", "bound", "gap", "nodes", "time"} for r in seen)
    nodes = [r["nodes"] for r in seen]
    assert nodes == sorted(nodes) and all(n == 1 or n % 25 == 0 for n in nodes)
    inc = [r["incumbent"] for r in seen]
    assert inc == sorted(inc) and inc[-1] <= out.objective + 1e-9
    for r in seen:
        assert r["incumbent"] - 1e-9 <= opt <= r["bound"] + 1e-9
        assert r["gap"] == pytest.approx((r["bound"] - r["incumbent"]) / r["incumbent"])
    bounds = [r["bound"] for r in seen]
    assert all(a >= b - 1e-9 for a, b in zip(bounds, bounds[1:]))  # best-first: never rises


def test_mip_rel_gap_stops_within_the_gap_and_keeps_the_bound_proven():
    """A loose mip_rel_gap closes nodes within the gap of the incumbent: the result is within the gap
    of the optimum and the bound still covers the optimum (``pruned``). Catches: the pruned bound not
    recorded (bound = incumbent < optimum, a false certificate) and the gap test using the
    absolute instead of the relative gap."""
    model, D, w = _model(seed=2, R=120, C=22, density=0.15, fractional=True)
    M = 4
    opt = _brute(D, w, M)
    tight = branch_and_cut(model, M, start=np.arange(M), heuristic=None)
    loose = branch_and_cut(model, M, start=np.arange(M), heuristic=None, mip_rel_gap=0.25)
    assert tight.objective == pytest.approx(opt) and tight.bound <= opt * (1 + 1e-6) + 1e-9
    assert loose.status == "optimal" and loose.nodes < tight.nodes
    assert loose.objective * 1.25 >= opt - 1e-9
    assert loose.bound >= opt - 1e-9 and loose.bound <= loose.objective * 1.25 + 1e-9
