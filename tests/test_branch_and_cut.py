"""branch_and_cut on tiny covering models against brute force: the time limit before a node's first
LP, the integrality prune (on for integral weights, off for fractional ones), the multi-start
start, and the ``threads`` option of the node LPs."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from markeropt.formulations.cover import CoverModel, _csr_to_runs
from markeropt.solvers import benders
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.greedy import greedy_swap, multi_start_swap

from _factory import brute_force_optimum, cover_model, half_weights


_model, _brute, _frac = cover_model, brute_force_optimum, half_weights  # tests/_factory.py



@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("M", [2, 3, 4])
def test_integral_weights_prune_and_match_brute_force(seed, M):
    model = _model(seed=seed, conflicts=[(0, 1), (2, 5)])
    opt = _brute(model, M)
    start = greedy_swap(model, M)
    for integral in (None, False):
        out = branch_and_cut(model, M, start=start, integral=integral)
        assert out.status == "optimal"
        assert out.objective == pytest.approx(opt, abs=1e-9)
        assert opt - 1e-9 <= out.bound <= opt * (1 + 1e-6) + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("M", [2, 3, 4])
def test_fractional_weights_keep_the_relative_gap(seed, M):
    model = _model(seed=seed, weights=_frac)
    tree = benders._Search(model, M, greedy_swap(model, M), mip_rel_gap=1e-6, n_groups=512, side_rows=None)
    assert not tree.integral  # auto-detection: the integrality prune is off
    assert not tree.int_closed(tree.best + 0.4)  # a half-unit improvement is still possible
    opt = _brute(model, M)
    out = branch_and_cut(model, M, start=greedy_swap(model, M))
    assert out.status == "optimal" and out.objective == pytest.approx(opt, abs=1e-9)
    assert out.bound >= opt - 1e-9


def test_fractional_weights_are_not_pruned_as_if_integral():
    """Forcing the prune on fractional weights can lose the optimum: auto-detection must not."""
    # a start worth 1.0 less than the optimum by 0.5: the integral rule would stop at once
    w = np.array([1.5, 1.0, 1.0])
    D = sp.csr_matrix(np.array([[1, 0], [0, 1], [0, 1]], dtype=float))  # col 0 → 1.5, col 1 → 2.0
    row, first, stop = _csr_to_runs(D)
    model = CoverModel(weight=w, run_row=row, run_first=first, run_stop=stop, columns=np.arange(2),
                       conflicts=np.zeros((0, 2), np.int64), row_of_pose=np.arange(3), total_weight=3.5)
    out = branch_and_cut(model, 1, start=np.array([0]))
    assert out.status == "optimal" and out.objective == pytest.approx(2.0)
    # forced on, the prune would stop at 1.5 (⌊2.0⌋ ≤ round(1.5)): why it must stay off here
    forced = branch_and_cut(model, 1, start=np.array([0]), integral=True)
    assert forced.objective == pytest.approx(1.5)


def test_integral_stop_reports_the_incumbent_as_bound():
    model = _model(seed=4)
    out = branch_and_cut(model, 3, start=greedy_swap(model, 3))
    assert out.status == "optimal" and out.bound == out.objective == _brute(model, 3)


def test_time_limit_before_the_first_lp_keeps_the_node_open(monkeypatch):
    """The limit strikes between the check at the top of the node loop and the node's first LP:
    the node must go back to the queue — status time_limit, bound ≥ the true optimum (before the
    fix the root was dropped, the queue was empty and the run claimed "optimal")."""
    model = _model(seed=5, R=60, C=14)
    M = 4
    opt = _brute(model, M)
    start = np.arange(M)  # a poor start, so the root cannot be closed at once
    assert model.covered_weight(start) < opt
    answers = iter([False])  # the top-of-loop check passes; the one inside separate() fires
    monkeypatch.setattr(benders, "_out_of_time", lambda deadline: next(answers, True))
    lp = {"n": 0}
    real_solve = benders.Master.solve

    def solve(self):
        lp["n"] += 1
        return real_solve(self)

    monkeypatch.setattr(benders.Master, "solve", solve)
    out = branch_and_cut(model, M, start=start, time_limit=1e9, heuristic=None)
    assert lp["n"] == 0  # the node's LP never ran
    assert out.status == "time_limit"
    assert out.bound >= opt - 1e-9
    assert out.objective == model.covered_weight(start)


@pytest.mark.parametrize("k", range(1, 16))
def test_time_limit_mid_tree_keeps_a_valid_bound(monkeypatch, k):
    """The limit at the k-th clock check, wherever in the loop that falls."""
    model = _model(seed=6, R=80, C=16)
    M = 5
    opt = _brute(model, M)
    n = {"k": 0}

    def fake(deadline):  # run out after some checks, at whatever point of the loop that falls
        n["k"] += 1
        return n["k"] > k

    monkeypatch.setattr(benders, "_out_of_time", fake)
    out = branch_and_cut(model, M, start=np.arange(M), time_limit=1e9, heuristic=None)
    assert out.status in ("time_limit", "optimal")
    assert out.bound >= opt - 1e-9
    if out.status == "optimal":
        assert out.objective == pytest.approx(opt)


@pytest.mark.parametrize("seed", [0, 1])
def test_multi_start_is_feasible_deterministic_and_no_worse(seed):
    model = _model(seed=seed, R=60, C=14, conflicts=[(0, 1), (3, 4), (4, 5)])
    M = 4
    a = multi_start_swap(model, M, starts=10, seed=seed)
    b = multi_start_swap(model, M, starts=10, seed=seed)
    assert np.array_equal(a, b) and len(a) == M
    bad = {tuple(p) for p in model.conflicts.tolist()}
    assert not any(tuple(sorted(p)) in bad for p in itertools.combinations(a.tolist(), 2))
    assert model.covered_weight(a) >= model.covered_weight(greedy_swap(model, M))
    assert model.covered_weight(a) <= _brute(model, M)


def test_threads_option_reaches_the_node_lps(monkeypatch):
    seen = []
    real = benders.Master.__init__

    def init(self, *a, **k):
        real(self, *a, **k)
        v = self.h.getOptionValue("threads")
        seen.append(v[1] if isinstance(v, tuple) else v)  # (status, value) in some highspy versions

    monkeypatch.setattr(benders.Master, "__init__", init)
    model = _model(seed=7)
    out = branch_and_cut(model, 3, start=greedy_swap(model, 3), threads=1)
    assert seen == [1] and out.status == "optimal"


def test_a_cut_pool_shared_across_M_keeps_every_result():
    """Cuts separated for one M bound the rows for every M: solving M = 1..5 with one pool gives the
    brute-force optima with valid bounds. Mutation guarded: a pool cut recorded with the wrong group
    or constant (a bound below the optimum, or a wrong layout)."""
    from markeropt.solvers.cut_pool import CutPool

    model = _model(R=60, C=14, density=0.2, seed=3)
    pool = CutPool()
    for M in range(1, 6):
        best = _brute(model, M)
        out = branch_and_cut(model, M, start=greedy_swap(model, M), n_groups=8, pool=pool)
        assert out.status == "optimal" and out.objective == pytest.approx(best) and out.bound >= best - 1e-9
        if M > 2:
            assert out.info["pool_cuts"] > 0  # the earlier solves' cuts were handed on
    # a different model empties the pool instead of lending it cuts that are not its own
    other = _model(R=60, C=14, density=0.2, seed=4)
    n = len(pool)
    pool.attach(other, 8)
    assert n > 0 and len(pool) == 0


def test_coverage_curve_with_shared_cuts_equals_separate_solves():
    from pathlib import Path

    import markeropt as mo
    from markeropt.placement.curve import coverage_curve

    sc = mo.load_scenario(Path(__file__).resolve().parents[1] / "models" / "ci" / "lroom.toml")
    shared = coverage_curve(sc, [1, 2, 3, 4], share_cuts=True, polish=False, solver="branch-and-cut")
    alone = [mo.solve_placement(sc, M, polish=False, solver="branch-and-cut") for M in (1, 2, 3, 4)]
    for a, b in zip(shared, alone):
        assert a.status == b.status == "optimal"
        assert a.coverage == pytest.approx(b.coverage, abs=1e-12) and a.bound == pytest.approx(b.bound, abs=1e-9)
    assert "pool_cuts" in shared[-1].info and "pool_cuts" not in alone[-1].info
