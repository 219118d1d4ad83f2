"""Fattened slots and their refinement: a proven bound on the continuous optimum (issue 8, part 2)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import _factory

import markeropt as mo
from markeropt.candidates.exact import _conflicts
from markeropt.coverage.evaluate import evaluate_coverage, marker_views
from markeropt.errors import SolverError
from markeropt.formulations.cover import reduce_cover
from markeropt.placement.refine import fattened_candidates, slot_stretches, split_stretches
from markeropt.io.scenario_file import scenario_from_dict
from markeropt.solvers.benders import branch_and_cut
from markeropt.solvers.greedy import greedy_swap


def with_sep(sc, sep):
    return dataclasses.replace(sc, markers=dataclasses.replace(sc.markers, min_separation_m=float(sep)))


def samples(sc, step):
    """Every face sampled every ``step`` m over [m, W − m]: (face, offset) arrays and the poses each sees."""
    m = sc.markers.edge_margin_m
    pts = [(f, o) for f, W in enumerate(mo.site_of(sc).faces.length) for o in np.arange(m, W - m + 1e-12, step)]
    seen = np.array([marker_views(sc, [p]) > 0 for p in pts])  # (P, K)
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts]), seen


def sampled_optimum(sc, M, step=0.02):
    """Best covered weight over layouts of M points of a ``step`` sampling, the separation kept (M ≤ 2)."""
    f, o, seen = samples(sc, step)
    w = mo.site_of(sc).poses.weight
    if M == 1:
        return float((seen * w).sum(axis=1).max())
    both = seen[:, None, :] | seen[None, :, :]  # (P, P, K)
    val = (both * w).sum(axis=2)
    sep = sc.markers.min_separation_m
    bad = (f[:, None] == f[None, :]) & (np.abs(o[:, None] - o[None, :]) < sep - 1e-9)
    return float(np.where(bad, -1.0, val).max())


def fattened_bound(sc, M):
    """The proven optimum of the covering MILP over the unrefined slot stretches."""
    model = reduce_cover(fattened_candidates(sc, *slot_stretches(sc)))
    bc = branch_and_cut(model, M, start=greedy_swap(model, M))
    assert bc.status == "optimal"
    return bc.bound


def test_stretches_cover_the_faces_and_hold_their_slots():
    sc = _factory.micro(6, 5)
    face, start, end = slot_stretches(sc)
    slots = mo.site_of(sc).slots
    assert np.array_equal(face, slots.face)
    assert np.all((start <= slots.offset) & (slots.offset <= end))
    m = sc.markers.edge_margin_m
    for f in np.unique(face):  # consecutive, from m to W − m
        a, b = start[face == f], end[face == f]
        assert a[0] == pytest.approx(m) and b[-1] == pytest.approx(mo.site_of(sc).faces.length[f] - m)
        assert np.allclose(a[1:], b[:-1])


def test_fattened_runs_are_the_poses_seeing_any_point():
    sc = _factory.micro(8, 3)
    face, start, end = split_stretches(sc, *slot_stretches(sc), which=np.arange(len(mo.site_of(sc).slots)), pieces=3)
    A = fattened_candidates(sc, face, start, end).matrix().toarray()
    iv = mo.site_of(sc).visibility
    for s in range(len(face)):
        meets = (iv.face == face[s]) & (iv.lo <= end[s] + 1e-9) & (iv.hi >= start[s] - 1e-9)
        assert set(np.flatnonzero(A[:, s])) == set(iv.pose[meets])
        # ... a superset of what any point of the stretch sees
        for o in np.linspace(start[s], end[s], 5):
            assert set(iv.contains(int(face[s]), float(o))) <= set(np.flatnonzero(A[:, s]))


def test_stretch_conflicts_only_when_every_pair_is_too_close():
    face = np.array([0, 0, 0, 0, 1])
    start = np.array([0.0, 0.1, 0.2, 0.5, 0.0])
    end = np.array([0.1, 0.2, 0.5, 0.6, 0.1])
    pairs = set(map(tuple, _conflicts(face, start, 0.25, until=end).tolist()))
    # [0, .1]–[.1, .2]: farthest pair 0.2 < 0.25; [.1, .2]–[.2, .5]: 0.4; [.2, .5]–[.5, .6]: 0.4
    assert pairs == {(0, 1)}
    brute = {(a, b) for a in range(5) for b in range(a + 1, 5)
             if face[a] == face[b] and max(end[b] - start[a], end[a] - start[b]) < 0.25 - 1e-9}
    assert pairs == brute


def test_split_keeps_the_union_and_cuts_at_interval_ends():
    sc = _factory.micro(6, 5)
    face, start, end = slot_stretches(sc)
    which = np.array([1, 4])
    f2, a2, b2 = split_stretches(sc, face, start, end, which, pieces=3)
    assert len(f2) > len(face)
    order = np.lexsort((a2, f2))
    assert np.array_equal(order, np.arange(len(f2)))
    for f in np.unique(face):  # still consecutive from the face's first start to its last end
        assert np.allclose(a2[f2 == f][1:], b2[f2 == f][:-1])
        assert a2[f2 == f][0] == start[face == f][0] and b2[f2 == f][-1] == end[face == f][-1]
    iv = mo.site_of(sc).visibility
    ends = np.r_[iv.lo, iv.hi]
    new = set(np.r_[a2, b2]) - set(np.r_[start, end])
    for c in new:  # every cut is an interval endpoint, or a midpoint when the stretch holds none
        s = int(np.flatnonzero((face == f2[np.flatnonzero(a2 == c)[0]]) & (start < c) & (c < end))[0])
        inner = ends[(np.r_[iv.face, iv.face] == face[s]) & (ends > start[s] + 1e-9) & (ends < end[s] - 1e-9)]
        assert np.any(np.isclose(inner, c)) or (not len(inner) and c == pytest.approx((start[s] + end[s]) / 2))


@pytest.mark.parametrize("seed", [1, 2, 5, 7])
def test_fattened_bound_exact_slots_order(seed):
    # fattened bound ≥ continuous optimum (exact candidates, no separation, or M = 1) ≥ slot optimum
    sc = with_sep(_factory.micro(8, seed), 0.0)
    for M in (1, 2):
        ex = mo.solve_placement(sc, M, candidates="exact")
        sl = mo.solve_placement(sc, M)
        assert ex.info["guarantee"] == "continuous" and sl.info["guarantee"] == "slots"
        assert fattened_bound(sc, M) >= ex.covered_weight - 1e-9 >= sl.covered_weight - 2e-9
        assert ex.covered_weight >= sampled_optimum(sc, M, 0.05) - 1e-9


ENGINES = ["branch-and-cut", "scip", "highs"]


@pytest.mark.parametrize("solver", ENGINES)
@pytest.mark.parametrize("seed, sep", [(1, 0.0), (2, 0.0), (5, 0.0), (5, 0.2), (7, 0.2)])
def test_refined_equals_the_exact_optimum(seed, sep, solver):
    # every engine's refinement closes on the continuous optimum (the exact candidates, continuous-exact)
    sc = with_sep(_factory.micro(8, seed), sep)
    for M in (1, 2, 3):
        ex = mo.solve_placement(sc, M, candidates="exact")
        if not ex.info["candidates"]["continuous_exact"]:
            continue  # with conflicts the exact set is only a lower bound
        r = mo.solve_placement(sc, M, candidates="refine", solver=solver)
        assert r.status == "optimal" and r.info["guarantee"] == "continuous"
        assert r.covered_weight == pytest.approx(ex.covered_weight)
        assert r.bound == pytest.approx(r.coverage) and r.gap <= 1e-6
        assert evaluate_coverage(sc, r.markers) == pytest.approx(r.coverage)
        assert len(r.markers) == M


def ledge(tmp_path, sep):
    """One mountable wall (y = 0, 6 m) and six poses looking straight at it from 0.8 m with a narrow
    camera: three see about [1.8, 2.2], two [2.3, 2.7], one [3.8, 4.2]."""
    poses = [(2.0, -88), (2.0, -90), (2.0, -92), (2.5, -89), (2.5, -91), (4.0, -90)]
    f = tmp_path / "poses.csv"
    f.write_text("x,y,yaw_deg\n" + "".join(f"{x},0.8,{y}\n" for x, y in poses))
    return scenario_from_dict({
        "name": "ledge", "camera": {"fov_deg": 30.0, "range_m": 1.0},
        "markers": {"slot_spacing_m": 0.8, "min_separation_m": sep},
        "poses": {"file": str(f)},
        "boundary": [{"points": [[0, 0], [6, 0], [6, 3], [0, 3]], "unmountable_edges": [1, 2, 3]}],
    })


@pytest.mark.parametrize("solver", ENGINES)
def test_separation_binds_and_the_relaxation_stays_sound(tmp_path, solver):
    # 1 m apart: the unrefined stretches (0.8 m wide) never conflict, so the first bound ignores the
    # separation (6 poses: one stretch meets the first two groups); refinement has to find that a
    # marker for each of the first two groups would be too close, and certify 4 (with every engine)
    sc = ledge(tmp_path, 1.0)
    r = mo.solve_placement(sc, 2, candidates="refine", solver=solver)
    loose = mo.solve_placement(with_sep(sc, 0.0), 2, candidates="exact")
    assert loose.covered_weight == 5.0 and loose.info["guarantee"] == "continuous"
    assert sampled_optimum(sc, 2, 0.01) == 4.0
    assert r.status == "optimal" and r.covered_weight == 4.0 and r.bound * r.total_weight == pytest.approx(4.0)
    rounds = r.info["rounds"]
    assert rounds[0]["conflicts"] == 0 and rounds[0]["bound"] * 6 == pytest.approx(6.0)
    assert rounds[-1]["conflicts"] > 0 and len(rounds) > 2
    offs = sorted(mk.offset_m for mk in r.markers)
    assert offs[1] - offs[0] >= 1.0 - 1e-9


def test_unfinished_refinement_is_not_called_optimal():
    sc = _factory.micro(10, 2)
    one = mo.solve_placement(sc, 2, candidates="refine", refine_iterations=1)
    full = mo.solve_placement(sc, 2, candidates="refine")
    assert full.status == "optimal"
    assert one.status == "node_limit" and one.gap > 0  # one round leaves a gap on this room
    assert one.bound >= full.coverage - 1e-12 and one.coverage <= full.coverage + 1e-12
    assert one.info["candidates"]["kind"] == "refine" and "continuous bound" in one.message
    with pytest.raises(SolverError, match="refine_iterations"):
        mo.solve_placement(sc, 2, candidates="refine", refine_iterations=0)


def test_refined_layout_is_never_below_the_slot_paths_start():
    # the refinement's first lower bound is its slot MILP from the multi-start swap layout that
    # solve_placement's slot path starts from, polished: even when the limit stops that MILP at once,
    # the continuous layout covers at least that start (a greedy + swap start fell below it, room 1 M = 8)
    from markeropt.candidates.candidates import slot_candidates
    from markeropt.solvers.greedy import multi_start_swap

    from pathlib import Path

    sc = mo.load_scenario(Path(__file__).resolve().parents[1] / "models" / "room1.toml")
    model = reduce_cover(slot_candidates(sc))
    M = 8
    ms, gs = model.covered_weight(multi_start_swap(model, M)), model.covered_weight(greedy_swap(model, M))
    assert ms > gs  # the instance tells the two starts apart
    r = mo.solve_placement(sc, M, candidates="refine", time_limit=2.0, refine_iterations=1)
    assert r.covered_weight >= ms - 1e-9
    assert r.bound >= r.coverage and r.status != "optimal"
